"""The fixed evaluation protocols: what is run, and the sentence that states it."""

from __future__ import annotations

from typing import Any

PROTOCOL_V0: dict[str, Any] = {
    "version": "v0",
    "env": "DiffDrive-v0",
    "preset": "default",
    "scenes": ["paper", "clutter"],
    "seeds": list(range(20)),
    "episode_steps": 1000,
    "deduction": {"wrapper": "DeadReckoning", "method": "paper", "source": "measured"},
    "representative_episode": {"scene": "paper", "seed": 0},
}
PROTOCOL_V0_QUICK = {**PROTOCOL_V0, "version": "v0-quick", "seeds": [0, 1, 2], "episode_steps": 600}


def protocol_text(protocol: dict[str, Any]) -> str:
    p = protocol
    return (
        f"DiffDrive benchmark protocol {p['version']}: {p['env']} preset={p['preset']}, "
        f"scenes {', '.join(p['scenes'])}, seeds {p['seeds'][0]}..{p['seeds'][-1]} "
        f"({len(p['seeds'])} per scene), {p['episode_steps']} control periods per episode, "
        f"{p['deduction']['wrapper']}(method={p['deduction']['method']}, "
        f"source={p['deduction']['source']})"
    )


def episode_tasks(specs: list[str], protocol: dict[str, Any]) -> list[dict[str, Any]]:
    """Every (controller, scene, seed) episode of the protocol, in a fixed order."""
    rep = protocol["representative_episode"]
    return [
        {
            "name": spec,
            "spec": spec,
            "scene": scene,
            "seed": seed,
            "steps": protocol["episode_steps"],
            "method": protocol["deduction"]["method"],
            "source": protocol["deduction"]["source"],
            "keep_trajectory": scene == rep["scene"] and seed == rep["seed"],
        }
        for spec in specs
        for scene in protocol["scenes"]
        for seed in protocol["seeds"]
    ]
