"""The examples in examples/ run end to end, briefly, and print what docs/examples.md says they print.

Each runs in a subprocess (``sys.executable``, the repository root as cwd and first on
``PYTHONPATH``, the caller's environment: some machines set ``OPENBLAS_CORETYPE``) with short
episodes and few iterations.
"""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import coopfdi_env  # noqa: F401  (registers the gym ids)

pytest.importorskip("torchrl")
sb3_contrib = pytest.importorskip("sb3_contrib")

ROOT = Path(__file__).resolve().parents[2]
NUMBER = r"(-?\d+\.\d+|nan|-?inf)"


def _run(script: str, *args: str, timeout: float = 120) -> str:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, f"{script} exited {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done.stdout


MAPPO_LINE = re.compile(
    rf"^iteration (\d+)/(\d+)  frames (\d+)  episodes (\d+)  mean_episode_reward {NUMBER}  "
    rf"loss_objective {NUMBER}  loss_critic {NUMBER}  elapsed_s \d+\.\d$"
)


@pytest.mark.parametrize(
    "kind, max_cycles, frames, episodes",
    [
        ("task", 40, 80, 2),  # 40 control steps an episode: two per batch
        ("options", 40, 8, 2),  # 40 control steps, 4 decisions an episode: two per batch
    ],
)
def test_torchrl_mappo(kind, max_cycles, frames, episodes):
    iterations = 3
    out = _run(
        "torchrl_mappo.py",
        *("--env", kind, "--iterations", str(iterations), "--frames-per-batch", str(frames)),
        *("--max-cycles", str(max_cycles), "--seed", "1", "--epochs", "2"),
    )
    lines = out.splitlines()
    assert lines[0].startswith(f"torchrl_mappo: env {kind}, critic centralised (MAPPO), {iterations} iterations")
    rows = [m.groups() for m in map(MAPPO_LINE.match, lines) if m]
    assert len(rows) == iterations, out
    for k, row in enumerate(rows, start=1):
        it, n, frames_so_far, n_episodes, reward, objective, critic = row
        assert (int(it), int(n), int(frames_so_far)) == (k, iterations, k * frames)
        assert int(n_episodes) == episodes  # the robots end together: episodes end on the batch's steps
        assert all(math.isfinite(float(v)) for v in (reward, objective, critic)), row


SB3_ROLLOUT = re.compile(rf"^rollout (\d+)  timesteps (\d+)  episodes (\d+)  mean_episode_reward {NUMBER}  ")
SB3_EVAL = re.compile(rf"^eval episode (\d+)/(\d+)  seed (\d+)  reward {NUMBER}$")
SB3_MEAN = re.compile(rf"^eval mean_episode_reward {NUMBER} over (\d+) episodes$")


def test_sb3_maskable_ppo(tmp_path):
    save = tmp_path / "model"
    out = _run(
        "sb3_maskable_ppo.py",
        *("--timesteps", "64", "--n-steps", "32", "--batch-size", "32", "--max-cycles", "40"),
        *("--eval-episodes", "2", "--eval-seed", "7", "--seed", "1", "--save", str(save)),
    )
    lines = out.splitlines()
    assert lines[0].startswith("sb3_maskable_ppo: coopfdi_env/TeamOptions-v1, 64 timesteps, 4 decisions per episode")
    rollouts = [m.groups() for m in map(SB3_ROLLOUT.match, lines) if m]
    assert [(int(r[0]), int(r[1])) for r in rollouts] == [(1, 32), (2, 64)], out
    assert [int(r[2]) for r in rollouts] == [8, 16]  # 4 decisions an episode
    assert all(math.isfinite(float(r[3])) for r in rollouts)
    evals = [m.groups() for m in map(SB3_EVAL.match, lines) if m]
    assert [(int(e[0]), int(e[2])) for e in evals] == [(1, 7), (2, 8)], out
    rewards = [float(e[3]) for e in evals]
    assert all(math.isfinite(r) for r in rewards)
    (mean_line,) = [m.groups() for m in map(SB3_MEAN.match, lines) if m]
    assert int(mean_line[1]) == 2 and float(mean_line[0]) == pytest.approx(sum(rewards) / 2, abs=1e-3)
    # the saved model loads and acts on the env, within its masks
    model = sb3_contrib.MaskablePPO.load(tmp_path / "model.zip", device="cpu")
    env = gym.make("coopfdi_env/TeamOptions-v1", max_cycles=40)
    obs, _ = env.reset(seed=0)
    masks = env.unwrapped.action_masks()
    action, _ = model.predict(obs, action_masks=masks, deterministic=True)
    assert all(masks[i * 7 + int(a)] for i, a in enumerate(action))
