"""``coopfdi train --resume RUN``: a run killed with SIGKILL and resumed gives the uninterrupted run's model, bit for bit.

The section trains MaskablePPO on the option layer with rollouts of 45 decisions, which do not
align with the 30-decision episodes: the resume point falls inside episodes, so the batch's
snapshot has actions to replay. The killed run runs in a subprocess with the caller's
environment (the BLAS kernel it picks is the caller's).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import yaml

import coopfdi_env
from agents.ppo.config import HYPERPARAMS
from coopfdi_env.cli.commands import main as coopfdi_main

ROOT = str(Path(coopfdi_env.__file__).resolve().parents[1])
ROLLOUT = 3 * 45  # one team of three robots, 45 decisions each
TIMESTEPS = 24 * ROLLOUT
KILL_AFTER = 2 * ROLLOUT  # kill once a resume point at or after this many decisions is written
START_S = 300.0  # for the child to start and write that point, on a loaded machine


def _hyperparams(tmp: Path) -> Path:
    section = yaml.safe_load(HYPERPARAMS.read_text())["coopfdi_options_masked"]
    section = {**section, "n_steps": 45, "batch_size": 45, "n_epochs": 2}
    path = tmp / "ppo.yml"
    path.write_text(yaml.safe_dump({"resume_test": section}))
    return path


def _argv(tmp: Path, out: Path) -> list[str]:
    return [
        *("train", "--algo", "ppo", "--section", "resume_test", "--hyperparams", str(_hyperparams(tmp))),
        *("--timesteps", str(TIMESTEPS), "--seed", "5", "--n-envs", "1", "--checkpoint-every", "0"),
        *("--out", str(out), "--no-progress-bar"),
    ]


def _tensors(run: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(run / "model.zip") as zf:  # the networks and the optimiser's state, as torch saved them
        return {name: zf.read(name) for name in zf.namelist() if name.endswith(".pth")}


def _steps_logged(run: Path) -> list[str]:
    import csv

    with open(run / "progress.csv") as fh:
        return [row["time/total_timesteps"] for row in csv.DictReader(fh)]


def test_a_killed_run_resumes_to_the_uninterrupted_model(tmp_path):
    whole = tmp_path / "whole"
    assert coopfdi_main(_argv(tmp_path, whole)) == 0

    killed = tmp_path / "killed"
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import sys; from coopfdi_env.cli.commands import main; sys.exit(main({_argv(tmp_path, killed)!r}))",
        ],
        cwd=ROOT,
        env=dict(os.environ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    pointer = killed / "checkpoints" / "resume.json"
    deadline = time.monotonic() + START_S
    try:
        while True:
            if pointer.is_file() and json.loads(pointer.read_text())["timesteps"] >= KILL_AFTER:
                break
            assert child.poll() is None, f"the run ended before it was killed: {child.stderr.read().decode()[-2000:]}"
            assert time.monotonic() < deadline, "no resume point was written in time"
            time.sleep(0.02)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    assert not (killed / "model.zip").exists()
    at = json.loads(pointer.read_text())["timesteps"]
    assert KILL_AFTER <= at < TIMESTEPS and at % ROLLOUT == 0

    assert coopfdi_main(["train", "--resume", str(killed)]) == 0
    assert _tensors(killed) == _tensors(whole)
    assert json.loads((killed / "train.json").read_text())["timesteps"] == TIMESTEPS
    assert _steps_logged(killed) == _steps_logged(whole)  # the killed run's rows to the point, then the resumed
    assert (
        json.loads((killed / "train.json").read_text())["first_episode_seeds"]
        == json.loads((whole / "train.json").read_text())["first_episode_seeds"]
    )


def test_resume_without_a_point_or_with_arguments_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    with pytest.raises(SystemExit):
        coopfdi_main(["train", "--resume", str(tmp_path / "run")])
    assert "config.yml" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        coopfdi_main(["train", "--resume", str(tmp_path / "run"), "--timesteps", "10"])
    assert "drop --timesteps" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        coopfdi_main(["train", "--algo", "ppo"])
    assert "--timesteps: required" in capsys.readouterr().err
