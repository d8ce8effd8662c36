"""Team-steps per second of coopfdi's batched env beside VMAS, its scalar env and MPE2, in one run.

    pip install vmas --no-deps    # then gym, gym-notices==0.0.8, six, pyglet<=1.5.27 (pure python),
                                  # so that pip leaves the installed torch alone
    pip install mpe2              # or make bench
    python benchmarks/batched.py [--sizes 1,16,64,256,1024] [--steps S] [--repeats 3] [--json out.json]

What is measured, every figure in one process:

* VMAS ``navigation`` (3 agents, continuous actions, CPU, ``torch.set_num_threads(1)``) at
  ``num_envs`` N for each of ``--sizes``: team-steps/s = N * steps / seconds.
* ``coopfdi_env.batched_env(N, plant="kinematic", layers="both", seed_mode="fast")`` (3 robots,
  both FDI layers) at the same N, timed the same way, and its memory per team: the peak memory
  traced by ``tracemalloc`` (NumPy's arrays and Python's objects; not torch's) while a batch of N
  is constructed, reset and stepped :data:`MEMORY_STEPS` times, divided by N.
* The scalar envs, one team each (team-steps/s = steps/s): ``coopfdi_env.parallel_env(plant=
  "kinematic")`` wrapped in ``CooperativeFDI(ContinuousFDI(env, probe="auto"))``, the same env
  without the layers, and MPE2 ``simple_spread`` with N=3 continuous agents (the newest version the
  installed mpe2 has, see ``coopfdi_env.cli.bench``, whose timer the scalar rows use).

Method: every env is built afresh for each measurement, reset with ``--seed``, stepped
``warm-up`` steps (a tenth of the steps, at least 20), then timed over ``steps`` steps. The
random actions, uniform in the action space, are drawn up front for the warm-up and the timed
steps together (torch for VMAS, NumPy for the others), so what is timed is ``step`` itself. VMAS
is reset when all its N envs are done (at random actions its navigation episodes practically
never end); the batched env resets each team itself, in the step that ends it. Each measurement runs
``--repeats`` times, the envs interleaved so that drifts in the machine's load hit all alike;
the median is reported.

The steps per measurement (``--steps`` overrides both): :data:`SCALAR_STEPS` for the scalar
envs; for the batched envs at num_envs N, :func:`default_steps` (1000 up to N=64, then fewer, as
1000 * sqrt(64 / N)), which keeps each measurement at a few seconds and the whole run, with the
default sizes, under about three minutes on a 2-core machine.

These machines are shared and noisy: read the ratios (batched / VMAS, batched / scalar, scalar /
MPE2), measured in one run, rather than the absolute figures.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
import tracemalloc

import numpy as np

import coopfdi_env
from coopfdi_env.cli.bench import MPE2_MISSING, _mpe2_label, _time_parallel, mpe2_spread

SIZES = (1, 16, 64, 256, 1024)
SCALAR_STEPS = 6000
"""Steps per measurement of the scalar envs (about 2.5 s with both layers or MPE2)."""
MEMORY_STEPS = 10
"""Steps of the batch whose peak traced memory is the memory measurement."""
N_AGENTS = 3
SCALAR_BOTH = "coopfdi scalar, both layers"
VMAS_MISSING = (
    "(VMAS is not installed: pip install vmas --no-deps, then its pure-python deps; see this file's docstring)"
)


def default_steps(num_envs: int) -> int:
    """Steps per measurement of a batched env at ``num_envs``: 1000 up to 64, then 1000 * sqrt(64 / N), >= 100."""
    return max(100, min(1000, round(1000 * math.sqrt(64 / num_envs))))


def warmup_steps(steps: int) -> int:
    return max(20, steps // 10)


# --- batched envs --------------------------------------------------------------------------------


def make_vmas(num_envs: int, seed: int):
    import vmas

    return vmas.make_env(
        scenario="navigation",
        num_envs=num_envs,
        device="cpu",
        continuous_actions=True,
        n_agents=N_AGENTS,
        seed=seed,
    )


def time_vmas(num_envs: int, steps: int, seed: int) -> float:
    """Team-steps/s of VMAS navigation with ``num_envs`` envs, after a warm-up."""
    import torch

    env = make_vmas(num_envs, seed)
    env.reset(seed=seed)
    warm = warmup_steps(steps)
    generator = torch.Generator().manual_seed(seed)
    per_agent = []
    for space in env.action_space.spaces:  # a Tuple of one Box per agent
        low, high = torch.as_tensor(space.low), torch.as_tensor(space.high)
        draws = torch.rand((warm + steps, num_envs) + space.shape, generator=generator)
        per_agent.append(low + (high - low) * draws)
    actions = [[a[k] for a in per_agent] for k in range(warm + steps)]  # step k: one (N, 2) tensor per agent
    resets = 0

    def step(k: int) -> None:
        nonlocal resets
        _, _, dones, _ = env.step(actions[k])
        if dones.all():  # VMAS does not reset its envs itself
            resets += 1
            env.reset(seed=seed + resets)

    return _rate(step, num_envs, warm, steps)


def _rate(step, num_envs: int, warm: int, steps: int) -> float:
    """Team-steps/s of ``step(k)`` over steps ``warm .. warm + steps``, after ``warm`` untimed ones."""
    for k in range(warm):
        step(k)
    start = time.perf_counter()
    for k in range(warm, warm + steps):
        step(k)
    return num_envs * steps / (time.perf_counter() - start)


def make_batched(num_envs: int):
    return coopfdi_env.batched_env(num_envs, plant="kinematic", layers="both", seed_mode="fast")


def _batched_actions(env, num_envs: int, steps: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, (steps, num_envs, env.n_robots, env.act_dim)).astype(np.float32)


def time_batched(num_envs: int, steps: int, seed: int) -> float:
    """Team-steps/s of coopfdi's batched env (kinematic plant, both layers) at ``num_envs``, after a warm-up."""
    env = make_batched(num_envs)
    env.reset(seed=seed)
    warm = warmup_steps(steps)
    actions = _batched_actions(env, num_envs, warm + steps, seed)
    return _rate(lambda k: env.step(actions[k]), num_envs, warm, steps)  # its teams reset themselves


def batched_memory(num_envs: int, seed: int, steps: int = MEMORY_STEPS) -> float:
    """Bytes per team: the peak memory tracemalloc traces (NumPy and Python) while a batch of
    ``num_envs`` is constructed, reset and stepped ``steps`` times, divided by ``num_envs``.

    The actions are drawn step by step, so one step's actions (24 bytes a team) are in the peak.
    """
    rng = np.random.default_rng(seed)
    tracemalloc.start()
    try:
        env = make_batched(num_envs)
        env.reset(seed=seed)
        shape = (num_envs, env.n_robots, env.act_dim)
        for _ in range(steps):
            env.step(rng.uniform(-1.0, 1.0, shape).astype(np.float32))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak / num_envs


# --- scalar envs ---------------------------------------------------------------------------------


def scalar_candidates():
    """(label, factory) of the scalar envs; MPE2's label names its version."""
    spread = mpe2_spread()
    if spread is None:
        raise SystemExit(MPE2_MISSING)
    name, module = spread
    return [
        (
            SCALAR_BOTH,
            lambda: coopfdi_env.CooperativeFDI(
                coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic"), probe="auto")
            ),
        ),
        ("coopfdi scalar, no layers", lambda: coopfdi_env.parallel_env(plant="kinematic")),
        (_mpe2_label(name), lambda: module.parallel_env(N=N_AGENTS, max_cycles=25, continuous_actions=True)),
    ]


def time_scalar(factory, steps: int, seed: int) -> float:
    """Steps/s (= team-steps/s) of a PettingZoo parallel env, after a warm-up (the timer of ``coopfdi bench``)."""
    env = factory()
    _time_parallel(env, warmup_steps(steps), seed)
    rate = _time_parallel(env, steps, seed)
    env.close()
    return rate


# --- the run -------------------------------------------------------------------------------------


def measure(sizes, steps: int | None, repeats: int, seed: int) -> dict:
    import torch

    try:
        import vmas  # noqa: F401
    except ModuleNotFoundError as err:
        if err.name != "vmas":
            raise
        raise SystemExit(VMAS_MISSING) from None
    if not hasattr(coopfdi_env, "batched_env"):  # before any measurement, not after minutes of them
        raise SystemExit("coopfdi_env.batched_env is missing: this benchmark measures it")
    torch.set_num_threads(1)
    scalars = scalar_candidates()
    vmas_rates: dict[int, list[float]] = {n: [] for n in sizes}
    batched_rates: dict[int, list[float]] = {n: [] for n in sizes}
    scalar_rates: dict[str, list[float]] = {label: [] for label, _ in scalars}
    for _ in range(repeats):  # interleaved, so that drifts in the machine's load hit all alike
        for n in sizes:
            n_steps = steps or default_steps(n)
            vmas_rates[n].append(time_vmas(n, n_steps, seed))
            batched_rates[n].append(time_batched(n, n_steps, seed))
        for label, factory in scalars:
            scalar_rates[label].append(time_scalar(factory, steps or SCALAR_STEPS, seed))
    memory = {n: batched_memory(n, seed) for n in sizes}
    return {
        "vmas": {n: statistics.median(r) for n, r in vmas_rates.items()},
        "batched": {n: statistics.median(r) for n, r in batched_rates.items()},
        "batched_bytes_per_team": memory,
        "scalar": {label: statistics.median(r) for label, r in scalar_rates.items()},
    }


def mpe2_row(results: dict) -> str:
    return next(label for label in results["scalar"] if label.startswith("MPE2 "))


def report(results: dict, steps: int | None, repeats: int) -> str:
    scalar_both = results["scalar"][SCALAR_BOTH]
    lines = [
        f"team-steps/s (N * steps / s), median of {repeats}; 3 agents or robots per team; "
        "memory: peak tracemalloc-traced (NumPy + Python) bytes / N",
        f"{'N':>6s} {'steps':>6s} {'VMAS nav':>10s} {'batched':>10s} {'/ VMAS':>8s} {'/ scalar':>9s} {'KiB/team':>9s}",
    ]
    for n, vmas_rate in results["vmas"].items():
        rate = results["batched"][n]
        kib = results["batched_bytes_per_team"][n] / 1024
        lines.append(
            f"{n:6d} {steps or default_steps(n):6d} {vmas_rate:10.0f} {rate:10.0f} "
            f"{rate / vmas_rate:8.2f} {rate / scalar_both:9.2f} {kib:9.1f}"
        )
    ref = results["scalar"][mpe2_row(results)]
    lines += ["", f"{'scalar env (one team)':36s} {'steps':>6s} {'team-steps/s':>12s} {'x MPE2':>8s}"]
    for label, rate in results["scalar"].items():
        lines.append(f"{label:36s} {steps or SCALAR_STEPS:6d} {rate:12.0f} {rate / ref:8.2f}")
    lines.append("(batched: coopfdi_env.batched_env, kinematic plant, both layers; / scalar: over scalar both layers)")
    return "\n".join(lines)


def record(results: dict, args) -> dict:
    import torch
    import vmas

    scalar_both = results["scalar"][SCALAR_BOTH]
    ref = mpe2_row(results)
    sizes = list(results["vmas"])
    return {
        "sizes": sizes,
        "steps": {str(n): args.steps or default_steps(n) for n in sizes},
        "scalar_steps": args.steps or SCALAR_STEPS,
        "repeats": args.repeats,
        "seed": args.seed,
        "versions": {"vmas": vmas.__version__, "torch": torch.__version__, "coopfdi_env": coopfdi_env.__version__},
        "torch_threads": torch.get_num_threads(),
        "team_steps_per_s": {
            "vmas_navigation": {str(n): r for n, r in results["vmas"].items()},
            "coopfdi_batched_both_layers": {str(n): r for n, r in results["batched"].items()},
            "scalar": results["scalar"],
        },
        "batched_bytes_per_team_tracemalloc": {str(n): b for n, b in results["batched_bytes_per_team"].items()},
        "ratios": {
            "batched_over_vmas": {str(n): results["batched"][n] / results["vmas"][n] for n in sizes},
            "batched_over_scalar_both": {str(n): results["batched"][n] / scalar_both for n in sizes},
            "scalar_both_over_mpe2": scalar_both / results["scalar"][ref],
        },
        "reference": ref,
    }


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"expected sizes >= 1, got {text!r}")
    return sizes


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes", type=_sizes, default=list(SIZES), help="num_envs N, comma-separated (default 1,16,64,256,1024)"
    )
    parser.add_argument(
        "--steps",
        type=int,
        help=f"steps per measurement for every env (default: {SCALAR_STEPS} for the scalar envs, "
        "1000 * sqrt(64 / N) within [100, 1000] for the batched envs at N)",
    )
    parser.add_argument("--repeats", type=int, default=3, help="measurements per env and N; the median is kept")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if (args.steps is not None and args.steps < 1) or args.repeats < 1:
        parser.error("--steps and --repeats must be >= 1")
    start = time.perf_counter()
    results = measure(args.sizes, args.steps, args.repeats, args.seed)
    print(report(results, args.steps, args.repeats))
    print(f"(total {time.perf_counter() - start:.0f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(record(results, args), fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
