"""The BenchMARL route (docs/benchmarl.md): examples/benchmarl_mappo.py and coopfdi_env.benchmarl, run in the benchmarl env.

BenchMARL 1.5 pins torchrl < 0.12 and the main env has a newer one, so these run in an env of
their own, ``.venv-benchmarl`` at the repository's root (``make test`` builds it first), or the one
``COOPFDI_BENCHMARL_VENV`` names. A missing env fails these tests; ``COOPFDI_SKIP_BENCHMARL=1``
skips them knowingly.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VENV_VAR = "COOPFDI_BENCHMARL_VENV"
SKIP_VAR = "COOPFDI_SKIP_BENCHMARL"
TIMEOUT_S = 300

# Logged by BenchMARL's csv logger for every MAPPO run of either task (scalars/<key>.csv).
COMMON_KEYS = {
    "collection_reward_episode_reward_mean",
    "collection_robot_reward_episode_reward_mean",
    "eval_reward_episode_reward_mean",
    "train_robot_loss_objective",
    "train_robot_loss_critic",
    "train_robot_loss_entropy",
    "collection_robot_info_continuous_probabilities",
    "collection_robot_info_cooperative_sonar_status",
    "counters_iter",
}
TASK_KEYS = {"task": COMMON_KEYS, "options": COMMON_KEYS | {"collection_robot_info_options_steps"}}


def _benchmarl_python() -> Path:
    if os.environ.get(SKIP_VAR) == "1":
        pytest.skip(f"{SKIP_VAR}=1: the BenchMARL env's tests are skipped on purpose")
    venv = Path(os.environ.get(VENV_VAR, ROOT / ".venv-benchmarl"))
    python = venv / "bin" / "python"
    if not python.exists():
        pytest.fail(
            f"no BenchMARL env at {venv} ({python} is missing): `make .venv-benchmarl/.installed` builds it "
            f"(`make test` does first), {VENV_VAR} names another; {SKIP_VAR}=1 skips these tests"
        )
    return python


def _run(args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ)  # OPENBLAS_CORETYPE and the like, where a machine sets them
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])  # this tree's code
    return subprocess.run(
        [str(_benchmarl_python()), *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT_S
    )


def _read_scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    scalars = {}
    for path in folder.rglob("scalars/*.csv"):
        rows = [line.split(",") for line in path.read_text().splitlines() if line.strip()]
        scalars[path.stem] = [(int(float(step)), float(value)) for step, value in rows]
    return scalars


def test_module_checks_in_the_benchmarl_env():
    """tests/examples/benchmarl_checks.py: registry, configs and their errors, specs, seeds, MAPPO's masks."""
    proc = _run(["-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/examples/benchmarl_checks.py"])
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-3000:]
    assert " passed" in proc.stdout and "failed" not in proc.stdout


@pytest.mark.parametrize("task", ["task", "options"])
def test_mappo_example_logs_hold_no_nan(task, tmp_path):
    iterations = 2
    proc = _run(["examples/benchmarl_mappo.py", "--task", task, "--quick", "--out", str(tmp_path)])
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    assert "none NaN or infinite" in proc.stdout

    scalars = _read_scalars(tmp_path)
    missing = TASK_KEYS[task] - set(scalars)
    assert not missing, f"not logged: {sorted(missing)}; logged: {sorted(scalars)}"
    assert not [key for key in scalars if "truth" in key]  # FlatInfo leaves the ground truth out
    not_finite = {key: rows for key, rows in scalars.items() if not all(math.isfinite(v) for _, v in rows)}
    assert not not_finite, not_finite
    assert [step for step, _ in scalars["collection_reward_episode_reward_mean"]] == list(range(iterations))
    assert [value for _, value in scalars["counters_iter"]] == [float(i) for i in range(iterations)]
    assert all(rows for rows in scalars.values()), [key for key, rows in scalars.items() if not rows]


def test_module_without_benchmarl_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "benchmarl", None)  # as if not installed (the main env has none either)
    monkeypatch.delitem(sys.modules, "coopfdi_env.benchmarl", raising=False)
    with pytest.raises(ImportError, match=r'pip install "coopfdi-env\[benchmarl\]" in an env of its own'):
        import coopfdi_env.benchmarl  # noqa: F401
