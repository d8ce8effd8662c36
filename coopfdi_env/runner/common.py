"""What ``coopfdi reproduce`` and ``coopfdi sweep`` share: the output folder, progress bars, matplotlib."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from coopfdi_env.errors import CoopFDIError

__all__ = ["Interrupted", "check_out_dir", "need_matplotlib", "pyplot", "progress_bars"]


class Interrupted(CoopFDIError):
    """Stopped after ``Execution.max_new_runs`` new runs (the records so far are in runs.jsonl)."""


def check_out_dir(out: Path) -> Path:
    """``out`` created if needed and writable, else a ``ValueError`` that says why."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(
            f"--out: expected a folder that can be created, got {str(out)!r} ({err.strerror or err})"
        ) from None
    if not out.is_dir():
        raise ValueError(f"--out: expected a folder, got {str(out)!r} (a file)")
    probe = out / f".coopfdi-write-test-{os.getpid()}"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ValueError(f"--out: expected a writable folder, got {str(out)!r} ({err.strerror or err})") from None
    return out


def need_matplotlib() -> None:
    """A ``ValueError`` naming the extra to install when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ValueError("figures need matplotlib: pip install 'coopfdi-env[report]', or pass --no-figures") from None


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def progress_bars(plan_counts: dict[str, int], done_counts: dict[str, int], enabled: bool) -> dict:
    """One tqdm bar per campaign (not the pairwise draws) on a terminal's stderr; {} otherwise."""
    if not enabled or not sys.stderr.isatty():
        return {}
    try:
        from tqdm import tqdm
    except ImportError:  # the report extra brings it; without it, no bars
        return {}

    tqdm.monitor_interval = 0  # no monitor thread: the process pool may fork after this
    bars = {}
    for pos, (campaign, total) in enumerate(c for c in plan_counts.items() if c[0] != "pairwise"):
        bars[campaign] = tqdm(
            total=total,
            initial=done_counts.get(campaign, 0),
            desc=f"{campaign:7s}",
            unit="run",
            file=sys.stderr,
            position=pos,
            leave=True,
            dynamic_ncols=True,
        )
    return bars
