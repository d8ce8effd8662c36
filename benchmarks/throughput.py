"""Parallel steps per second with random actions, beside MPE2 in the same run: ``coopfdi bench``.

    python benchmarks/throughput.py [--steps 20000] [--repeats 3] [--json out.json]

The code lives in ``coopfdi_env.cli.bench`` so that the console script and this file are one thing.
"""

from coopfdi_env.cli.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
