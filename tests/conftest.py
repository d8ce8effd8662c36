import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
# One torch (OpenMP) thread per test process: the suite runs on `pytest -n 2` over 2 cores, and
# intra-op threads on top of that oversubscribe them (a small PPO update then runs 5x slower).
os.environ.setdefault("OMP_NUM_THREADS", "1")
