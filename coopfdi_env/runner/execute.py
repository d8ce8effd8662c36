"""Backends: run chunks of tasks in this process, in a local process pool, as Ray tasks, or batched.

:func:`execute` yields each chunk's records as soon as the chunk finishes, in completion order;
callers key the records (results never depend on the order, the worker count or the backend).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from coopfdi_env._lifeline import die_with_parent

from .tasks import run_chunk

__all__ = ["chunked", "execute", "map_chunks", "RayUnavailable"]


class RayUnavailable(ValueError):
    """--backend ray without ray installed, or a cluster that cannot be reached."""


def chunked(tasks: Sequence, size: int) -> list[list]:
    return [list(tasks[k : k + size]) for k in range(0, len(tasks), size)]


def _pool_context():
    """fork on Linux when this process runs one thread (workers inherit the imported package, no
    re-import); forkserver (or the platform's default) otherwise, since forking a threaded process
    can deadlock."""
    methods = multiprocessing.get_all_start_methods()
    if sys.platform.startswith("linux") and "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        return multiprocessing.get_context("forkserver")
    return multiprocessing.get_context()


def execute(
    config: dict, chunks: Sequence[Sequence], *, workers: int, backend: str = "local", ray_address: str | None = None
) -> Iterator[list[dict]]:
    """Yield the records of each chunk of tasks as it completes."""
    if not chunks:
        return
    if backend == "ray":
        yield from _ray(config, chunks, workers, ray_address)
    elif backend == "batched":
        yield from _batched(config, chunks, workers)
    elif workers == 1:
        for chunk in chunks:
            yield run_chunk(config, chunk)
    else:
        yield from _pool(config, chunks, workers)


def map_chunks(fn: Callable[[dict, Sequence], Any], config: dict, chunks: Sequence[Sequence], *, workers: int):
    """Yield ``(i, fn(config, chunks[i]))`` for every chunk, in completion order: in this process with
    one worker, else in the process pool ``coopfdi reproduce --workers`` uses. ``fn`` must be a
    module-level function (it is sent to the workers by name)."""
    if workers == 1:
        for i, chunk in enumerate(chunks):
            yield i, fn(config, chunk)
        return
    yield from _pool(config, [(i, fn, c) for i, c in enumerate(chunks)], workers, fn=_indexed)


def _indexed(config: dict, item: tuple) -> tuple:
    i, fn, chunk = item
    return i, fn(config, chunk)


BATCH_RUNS = 1000  # runs per batched env (``--backend batched``)


def _batched(config: dict, chunks: Sequence[Sequence], workers: int) -> Iterator[list[dict]]:
    """The layer-1 and layer-2 runs of the kinematic plant on the batched env in this process
    (:mod:`coopfdi_env.runner.batched`), the other tasks in the process pool meanwhile."""
    from .batched import batchable, run_batch

    mine = [t for chunk in chunks for t in chunk if batchable(config, t)]
    rest = [kept for kept in ([t for t in chunk if not batchable(config, t)] for chunk in chunks) if kept]

    def batches() -> Iterator[list[dict]]:
        for tasks in chunked(mine, BATCH_RUNS):
            yield run_batch(config, tasks)

    if workers == 1 or not rest:
        yield from batches()
        for chunk in rest:
            yield run_chunk(config, chunk)
        return
    yield from _pool(config, rest, workers, meanwhile=batches())


def _pool(
    config: dict,
    chunks: Sequence[Sequence],
    workers: int,
    meanwhile: Iterator[list[dict]] | None = None,
    fn: Callable[[dict, Sequence], Any] = run_chunk,
) -> Iterator[Any]:
    """``fn(config, chunk)`` of each chunk in a process pool (by default the records of a chunk of
    tasks), in completion order; ``meanwhile`` (records made in this process) is run and yielded
    while the pool works. The workers end with this process (``coopfdi_env._lifeline``)."""
    context = _pool_context()
    with ProcessPoolExecutor(workers, context, initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
        pending = {pool.submit(fn, config, chunk) for chunk in chunks}
        try:
            if meanwhile is not None:
                yield from meanwhile
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()


def _ray(config: dict, chunks: Sequence[Sequence], workers: int, address: str | None) -> Iterator[list[dict]]:
    try:
        import ray
    except ImportError:
        raise RayUnavailable("--backend ray: ray is not installed; pip install 'coopfdi-env[distributed]'") from None
    started = False
    if not ray.is_initialized():
        kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=True, logging_level="error")
        try:
            if address:
                ray.init(address=address, **kwargs)
            else:
                ray.init(num_cpus=workers, **kwargs)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise RayUnavailable(f"--ray-address {address!r}: cannot connect to Ray ({err})") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=2)(run_chunk)
        config_ref = ray.put(config)
        # at most a few tasks in flight per worker: records stream back as they finish
        queue = list(chunks)
        pending = []
        limit = max(2, 2 * workers)
        while queue or pending:
            while queue and len(pending) < limit:
                pending.append(remote.remote(config_ref, queue.pop(0)))
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()
