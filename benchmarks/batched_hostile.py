"""10^6 team-steps of hostile actions on the batched env: no NaN or inf, probabilities sum to 1.

    python benchmarks/batched_hostile.py [--num-envs 1024] [--team-steps 1000000] [--seed 0]

Every team has both FDI layers (``probe="policy"``) and more faults than the default draw (90 %
of the robots, onsets 1-15 s). A third of the teams drive saturated forward, a third alternate
full forward and full reverse every step, a third hold one wheel at full forward and the other
at full reverse (spinning, stuck in one command); every team asks for the probe every step.
Checked at every step: observations, rewards and layer-1 probabilities finite, each robot's
probabilities summing to 1 within 1e-12. Episodes end and restart throughout (600 steps each).
Prints the counts and the largest deviation of a sum from 1; exits 1 on a violation.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import coopfdi_env
from coopfdi_env.sim.faults import FaultDistribution

HOSTILE_FAULTS = FaultDistribution(p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, onset_range_s=(1.0, 15.0))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--team-steps", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    E = args.num_envs
    steps = -(-args.team_steps // E)
    env = coopfdi_env.batched_env(
        E, plant="kinematic", layers="both", seed_mode="fast", probe="policy", faults=HOSTILE_FAULTS
    )
    env.reset(seed=args.seed)
    kind = np.arange(E) % 3
    worst, bad, ended = 0.0, 0, 0
    start = time.perf_counter()
    for t in range(steps):
        act = np.ones((E, env.n_robots, env.act_dim), np.float32)  # saturated, probing
        act[kind == 1, :, :2] = 1.0 if t % 2 else -1.0  # alternating
        act[kind == 2, :, 1] = -1.0  # spinning on the spot
        obs, rewards, _, truncations, infos = env.step(act)
        p = infos["probabilities"]
        finite = np.isfinite(obs).all() and np.isfinite(rewards).all() and np.isfinite(p).all()
        deviation = float(np.abs(p.sum(axis=2) - 1.0).max())
        worst = max(worst, deviation)
        bad += int(not finite or deviation > 1e-12)
        ended += int(truncations.sum())
    seconds = time.perf_counter() - start
    print(
        f"{steps * E:,} team-steps ({E} teams x {steps} steps, {ended:,} episodes ended) in {seconds:.0f} s; "
        f"steps with a non-finite number or a sum off by > 1e-12: {bad}; largest |sum - 1|: {worst:.1e}"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
