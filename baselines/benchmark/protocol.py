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

# Every seed a training command draws is below EVAL_SEED_BASE (diffdrive-train refuses seeds
# that would reach it), so protocol v1 scores shipped policies on layouts, robots, floors and
# goals they never saw.
EVAL_SEED_BASE = 10_000_000
PROTOCOL_V1: dict[str, Any] = {
    "version": "v1",
    "tracks": {
        "roam": {"env": "DiffDrive-v0", "episode_steps": 1000},
        "nav": {
            "env": "DiffDriveNav-v0",
            "episode_steps": 1500,
            "goal_frames": ["odometry", "true"],
        },
    },
    "robots": ["default", "realistic"],
    "scenes": ["paper", "clutter"],
    "seeds": [EVAL_SEED_BASE + k for k in range(10)],
    "deduction": {"wrapper": "DeadReckoning", "method": "paper", "source": "measured"},
    "representative_episode": {"scene": "paper", "seed": EVAL_SEED_BASE},
}
PROTOCOL_V1_QUICK = {
    **PROTOCOL_V1,
    "version": "v1-quick",
    "tracks": {
        "roam": {**PROTOCOL_V1["tracks"]["roam"], "episode_steps": 600},
        "nav": {**PROTOCOL_V1["tracks"]["nav"], "episode_steps": 900},
    },
    "seeds": [EVAL_SEED_BASE + k for k in range(3)],
}
PROTOCOLS = {"v0": (PROTOCOL_V0, PROTOCOL_V0_QUICK), "v1": (PROTOCOL_V1, PROTOCOL_V1_QUICK)}

# Protocol v1 runs a controller on both tracks: each builtin is a pair of specs (roam, nav); a
# --controller SPEC is used for both, so its predict must take both observations (the nav one
# has the goal's two entries at the end).
BUILTIN_PAIRS = {
    "scripted": ("scripted", "baselines.scripted:GoToGoal"),
    "ppo": ("ppo", "baselines.ppo:NumpyPolicy.load_nav"),
    "random": ("random", "random"),
}


def protocol_text(protocol: dict[str, Any]) -> str:
    p = protocol
    if "tracks" in p:
        nav = p["tracks"]["nav"]
        return (
            f"DiffDrive benchmark protocol {p['version']}: tracks roam (DiffDrive-v0, "
            f"{p['tracks']['roam']['episode_steps']} periods) and nav (DiffDriveNav-v0, "
            f"{nav['episode_steps']} periods, goal frames {' and '.join(nav['goal_frames'])}), "
            f"robots {' and '.join(p['robots'])}, scenes {', '.join(p['scenes'])}, seeds "
            f"{p['seeds'][0]}..{p['seeds'][-1]} ({len(p['seeds'])} per scene), "
            f"{p['deduction']['wrapper']}(method={p['deduction']['method']}, "
            f"source={p['deduction']['source']})"
        )
    return (
        f"DiffDrive benchmark protocol {p['version']}: {p['env']} preset={p['preset']}, "
        f"scenes {', '.join(p['scenes'])}, seeds {p['seeds'][0]}..{p['seeds'][-1]} "
        f"({len(p['seeds'])} per scene), {p['episode_steps']} control periods per episode, "
        f"{p['deduction']['wrapper']}(method={p['deduction']['method']}, "
        f"source={p['deduction']['source']})"
    )


def episode_tasks(specs: list[str], protocol: dict[str, Any]) -> list[dict[str, Any]]:
    """Every episode of the protocol, in a fixed order (v1: controller, track, robot, scene,
    seed, goal frame; ``specs`` are controller names, builtin pairs or one spec for both)."""
    if "tracks" in protocol:
        return _v1_tasks(specs, protocol)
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


def _v1_tasks(names: list[str], protocol: dict[str, Any]) -> list[dict[str, Any]]:
    rep = protocol["representative_episode"]
    tasks = []
    for name in names:
        pair = BUILTIN_PAIRS.get(name, (name, name))
        for track, spec in zip(("roam", "nav"), pair):
            cfg = protocol["tracks"][track]
            for robot in protocol["robots"]:
                for scene in protocol["scenes"]:
                    for seed in protocol["seeds"]:
                        for frame in cfg.get("goal_frames", [None]):
                            tasks.append(
                                {
                                    "name": name,
                                    "spec": spec,
                                    "track": track,
                                    "env": cfg["env"],
                                    "preset": robot,
                                    "scene": scene,
                                    "seed": seed,
                                    "goal_frame": frame,
                                    "steps": cfg["episode_steps"],
                                    "method": protocol["deduction"]["method"],
                                    "source": protocol["deduction"]["source"],
                                    "keep_trajectory": track == "roam"
                                    and robot == "realistic"
                                    and scene == rep["scene"]
                                    and seed == rep["seed"],
                                }
                            )
    return tasks


def v1_specs(names: list[str]) -> list[str]:
    """The distinct specs that v1 builds for these controller names."""
    return list(dict.fromkeys(s for n in names for s in BUILTIN_PAIRS.get(n, (n, n))))
