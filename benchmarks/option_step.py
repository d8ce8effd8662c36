"""CPU time of a control step of the option batch (``TeamOptions``, 8 teams, the pymunk plant),
and of the team picture's update in it.

    python benchmarks/option_step.py [--teams 8] [--decisions 60] [--rounds 5] [--parts]

Random legal options (seed 0), 10 control steps a decision; after 5 decisions of warm-up, each
round times ``--decisions`` decisions by the process's CPU clock (``time.process_time``: less
moved by the other jobs of a shared machine than the wall clock) and prints the CPU ms per control
step of the whole batch; then the median. ``--parts`` also times, per team and control step,
``TeamPicture.update`` and ``TeamApproach.observe_team`` (which calls it), by a CPU timer around
each call (its own cost included). To compare two versions of the code, run this script in turn
with ``PYTHONPATH`` at each source tree (A B A B ...) and take the ratio pair by pair.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import coopfdi_env
from coopfdi_env.control.approach import TeamApproach
from coopfdi_env.control.team import TeamPicture
from coopfdi_env.task.batched import TeamOptions
from coopfdi_env.task.driver import OptionParams
from coopfdi_env.task.reward import RewardParams


def _timed(cls, name: str, spent: dict) -> None:
    inner = getattr(cls, name)

    def outer(*args, **kwargs):
        t = time.process_time_ns()
        out = inner(*args, **kwargs)
        spent[name] += time.process_time_ns() - t
        return out

    setattr(cls, name, outer)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--teams", type=int, default=8)
    ap.add_argument("--decisions", type=int, default=60, help="decisions (of 10 control steps) a round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--parts", action="store_true", help="also time the picture's update and observe_team")
    args = ap.parse_args()
    spent = {"update": 0, "observe_team": 0}
    if args.parts:
        _timed(TeamPicture, "update", spent)
        _timed(TeamApproach, "observe_team", spent)
    e = args.teams
    env = TeamOptions(e, OptionParams(decision_steps=10), rewards=RewardParams(meeting=1.0))
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run(decisions: int) -> None:
        for _ in range(decisions):
            masks = env.action_masks()
            env.step(np.array([[rng.choice(np.flatnonzero(masks[k, i])) for i in range(3)] for k in range(e)]))

    run(5)
    steps = 10 * args.decisions
    per_step = []
    for _ in range(args.rounds):
        spent.update(update=0, observe_team=0)
        t = time.process_time()
        run(args.decisions)
        per_step.append((time.process_time() - t) / steps * 1e3)
        line = f"{per_step[-1]:.3f} CPU ms per control step"
        if args.parts:
            calls = steps * e
            line += (
                f"; per team and control step: update {spent['update'] / calls / 1e3:.1f} us,"
                f" observe_team {spent['observe_team'] / calls / 1e3:.1f} us"
            )
        print(line)
    print(f"{coopfdi_env.__file__}: {e} teams, median {np.median(per_step):.3f} CPU ms per control step")


if __name__ == "__main__":
    main()
