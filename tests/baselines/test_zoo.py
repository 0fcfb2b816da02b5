"""rl-baselines3-zoo: baselines/zoo/ppo.yml holds diffdrive-train's PPO values for both ids, and
rl_zoo3 trains each id with it by the documented command."""

import ast
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.train import PPOConfig
from baselines.zoo import PPO_YML

ROOT = Path(__file__).resolve().parents[2]
IDS = ("DiffDrive-v0", "DiffDriveNav-v0")
NEEDS_ZOO = "needs rl_zoo3: install the zoo extra: pip install -e '.[train,zoo]'"


def _entries() -> dict:
    yaml = pytest.importorskip("yaml", reason="needs PyYAML (the zoo extra brings it)")
    return yaml.safe_load(PPO_YML.read_text())


def test_the_file_is_package_data_beside_the_module():
    assert PPO_YML == ROOT / "baselines" / "zoo" / "ppo.yml" and PPO_YML.is_file()
    text = (ROOT / "pyproject.toml").read_text()
    assert '"zoo/*.yml"' in text


@pytest.mark.parametrize("env_id", IDS)
def test_entries_hold_the_trainers_ppo_config(env_id):
    """Each entry's PPO values are PPOConfig's (the set-up of the shipped roam policy), so the
    file cannot drift from diffdrive-train."""
    cfg = PPOConfig()
    entry = _entries()[env_id]
    for key in (
        "n_steps",
        "batch_size",
        "n_epochs",
        "learning_rate",
        "gamma",
        "gae_lambda",
        "clip_range",
        "ent_coef",
    ):
        assert entry[key] == getattr(cfg, key), key
    assert entry["n_envs"] == cfg.num_envs and entry["n_envs"] * entry["n_steps"] == 2048
    assert entry["policy"] == "MlpPolicy" and entry["normalize"] is False
    call = ast.parse(entry["policy_kwargs"], mode="eval").body  # rl_zoo3 evals this string
    assert isinstance(call, ast.Call) and call.func.id == "dict"
    kwargs = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
    assert kwargs == {"net_arch": cfg.net_arch}
    assert entry["env_kwargs"] == {"scene": "clutter"}
    gym.make(env_id, **entry["env_kwargs"]).close()  # the kwargs are ones the env accepts


def test_the_module_form_reads_the_same_values():
    """--conf-file baselines.zoo: rl_zoo3 imports the module and reads ``hyperparams``."""
    import baselines.zoo

    assert baselines.zoo.hyperparams == _entries()
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = baselines.zoo.nothing


def _zoo_train(env_id: str, log_folder: Path, timesteps: int = 4096) -> Path:
    """The documented command (docs/guides/train-ppo.md), run from the repository root; the
    saved model's path."""
    command = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        env_id,
        "--gym-packages",
        "diffdrive_env",
        "--conf-file",
        "baselines/zoo/ppo.yml",
        "--num-threads",
        "1",
        "-n",
        str(timesteps),
        "--seed",
        "0",
        "--log-folder",
        str(log_folder),
    ]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    assert "Loading hyperparameters from: baselines/zoo/ppo.yml" in done.stdout
    return log_folder / "ppo" / f"{env_id}_1" / f"{env_id}.zip"


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_rl_zoo3_trains_each_id_with_the_file(env_id, tmp_path):
    pytest.importorskip("rl_zoo3", reason=NEEDS_ZOO)
    from stable_baselines3 import PPO

    path = _zoo_train(env_id, tmp_path)
    assert path.is_file()
    model = PPO.load(path, device="cpu")
    cfg = PPOConfig()
    assert model.num_timesteps == 4096  # two rollouts of 64 x 32
    assert (
        (model.n_envs, model.n_steps, model.batch_size, model.n_epochs)
        == (cfg.num_envs, cfg.n_steps, cfg.batch_size, cfg.n_epochs)
        == (64, 32, 1024, 5)
    )
    assert model.lr_schedule(1.0) == model.lr_schedule(0.0) == 3e-4 and model.gamma == 0.99
    assert model.policy.net_arch == [64, 64]
    env = gym.make(env_id, scene="clutter")
    assert model.observation_space == env.observation_space
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape == (2,)
    assert env.action_space.contains(action.astype(np.float32))
    if env_id == "DiffDrive-v0":
        # Same seed, same policy: a second run's parameters equal the first's bit for bit.
        again = PPO.load(_zoo_train(env_id, tmp_path / "again"), device="cpu")
        first, second = model.policy.state_dict(), again.policy.state_dict()
        assert first.keys() == second.keys()
        for name in first:
            assert np.array_equal(first[name].numpy(), second[name].numpy()), name
