"""``diffdrive-bench paper``: the seed paper's experiment, 21,000 control periods deduced."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.benchmark.report import write_episode_files
from baselines.benchmark.run import OutputFolder, marked_interrupted, write_record
from baselines.metrics import RPE_SEGMENT_M
from deduction import DeadReckoning
from diffdrive_env.rendering import robot_caption

PAPER_STEPS = 21_000  # control periods of the paper's Fig. 5


def run_paper(steps: int, out: Path, seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """The scripted avoider for ``steps`` control periods in the paper scene, deduced with the
    paper's method; the Fig. 5-style picture, TUM files and ``paper_replication.json`` go into
    ``out`` (replaced when the run completes, like the benchmark's)."""
    from tqdm import tqdm

    from baselines.scripted import ScriptedAvoider
    from deduction import deduce, drift_attribution, drift_summary, integration_floor, rpe

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    folder = OutputFolder(out, "paper")
    files = [
        "paper_true.tum",
        "paper_deduced.tum",
        "paper_replication.png",
        "paper_replication.json",
    ]
    out = folder.open()  # swapped in for the given folder when the run completes
    record = {"tool": "paper", "status": "running", "steps": steps, "files": files}
    write_record(out, record)
    with marked_interrupted(out, record):
        env = DeadReckoning(
            gym.make("DiffDrive-v0", scene="paper", max_episode_steps=steps), method="paper"
        )
        controller = ScriptedAvoider()
        obs, _ = env.reset(seed=seed)
        with tqdm(
            total=steps, unit="period", desc="paper replication", disable=not progress
        ) as bar:
            for _ in range(steps):
                action, _ = controller.predict(obs, deterministic=True)
                obs, _, terminated, truncated, _ = env.step(action)
                bar.update(1)
                if terminated or truncated:
                    break
        traj = env.trajectory()
        exact = deduce(
            traj.wheel_speeds, traj.dt, traj.wheel_radius, traj.track_width, "exact", traj.true[0]
        )
        summary = drift_summary(traj.true, traj.deduced)
        result = {
            "steps": len(traj),
            "seed": seed,
            "simulated_s": float(traj.t[-1]),
            "paper_method": summary,
            "drift_m_per_m": summary["final_drift_m"] / summary["path_length_m"],
            "rpe": {
                "definition": f"mean drift per metre over every {RPE_SEGMENT_M:g} m stretch of the "
                "true path (deduction.rpe, KITTI-style): translation in %, rotation in deg/m",
                "paper_method": rpe(traj.true, traj.deduced, length=RPE_SEGMENT_M),
                "exact_method": rpe(traj.true, exact, length=RPE_SEGMENT_M),
            },
            "exact_method": drift_summary(traj.true, exact),
            "integration_floor_m": integration_floor(
                traj.wheel_speeds, traj.dt, traj.wheel_radius, traj.track_width, traj.true[0]
            ),
            "attribution": drift_attribution(traj),
            "contact_steps": int(traj.collision.sum()),
        }
        write_episode_files(
            out,
            traj,
            "Paper replication (Fig. 5): scripted avoider, paper scene, "
            + robot_caption("default", env.unwrapped.episode_config.robot),
            prefix="paper_",
            extra={"deduced (exact method)": exact},
        )
        text = json.dumps(_null_for_nan(result), indent=2, allow_nan=False)
        (out / "paper_replication.json").write_text(text + "\n")
        record["status"] = "complete"
        write_record(out, record)
    folder.publish()
    return result


def _null_for_nan(value: Any) -> Any:
    """``value`` with every NaN float as None: strict JSON has no NaN (a run shorter than one
    RPE stretch has no RPE)."""
    if isinstance(value, dict):
        return {k: _null_for_nan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_null_for_nan(v) for v in value]
    return None if isinstance(value, float) and math.isnan(value) else value


def _pct(value: Any) -> str:
    """An RPE in % as the lines print it: 'n/a' for a path shorter than one stretch."""
    return "n/a (the path is shorter than one stretch)" if math.isnan(value) else f"{value:.2f} %"


def paper_lines(res: dict[str, Any]) -> list[str]:
    """The two lines the command prints (the README quotes them)."""
    p, e = res["paper_method"], res["exact_method"]
    return [
        f"paper method: {res['steps']} control periods ({res['simulated_s']:.0f} s), "
        f"path {p['path_length_m']:.1f} m, final drift {p['final_drift_m']:.3f} m "
        f"({p['final_drift_pct']:.2f} % of the path, {res['drift_m_per_m']:.4f} m/m), "
        f"ATE {p['ate_m']:.3f} m, RPE {_pct(res['rpe']['paper_method']['translation_pct'])}, "
        f"heading drift {p['heading_drift_deg_per_m']:.3f} deg/m",
        f"exact method: final drift {e['final_drift_m']:.3f} m ({e['final_drift_pct']:.2f} %), "
        f"ATE {e['ate_m']:.3f} m, RPE {_pct(res['rpe']['exact_method']['translation_pct'])}; "
        f"{res['contact_steps']} periods in contact",
    ]
