"""examples/cleanrl_ppo.py runs: a few PPO iterations on the batched vector env, in a child process."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINE = re.compile(r"iteration (\d+): ([\d,]+) steps/s, (\d+) episodes ended, mean return (\S+)")


def test_cleanrl_ppo_runs_and_reports_each_iteration():
    args = ["--num-envs", "8", "--num-steps", "30", "--iterations", "3", "--max-cycles", "20", "--epochs", "2"]
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "cleanrl_ppo.py"), *args],
        cwd=ROOT,
        env=dict(os.environ),  # the parent's environment (OPENBLAS_CORETYPE on some machines)
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    rows = [LINE.fullmatch(line) for line in out.stdout.strip().splitlines()]
    assert all(rows) and [int(r[1]) for r in rows] == [1, 2, 3], out.stdout
    # episodes of 20 steps, each followed by the reset step: they end at steps 19, 40, 61, 82 (from
    # 0), so iterations of 30 steps see 1, 1 and 2 ends of the 8 envs
    assert [int(r[3]) for r in rows] == [8, 8, 16], out.stdout
    assert all(math.isfinite(float(r[4])) for r in rows), out.stdout
