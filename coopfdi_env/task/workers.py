"""A batch of teams split over worker processes, each stepping its share as one batch.

``WorkerBatch(factory, num_envs, workers)``: ``factory(m)`` builds a batch of m teams (a
``TaskEnv``, ``TeamOptions`` or the core's
``batched_env``; it must be picklable: a module-level function or a ``functools.partial`` of one).
The E teams are cut into ``workers`` consecutive shares (``numpy.array_split``); worker w builds
its batch and steps it in its own process. The object has the batch interface that
``agents.ppo.vec.RobotVecEnv`` drives (``num_envs``, ``n_robots``, ``agents``, the per-robot spaces,
``reset(seed, options)``, ``step(actions)``, ``records(k)``; ``action_masks()`` and the seed
generators' ``seed_states()``/``set_seed_states()`` of batches that have them), and team k is the same team as in one
batch of E: ``reset(seed=s)`` gives it seed ``s + k`` whichever worker holds it, so the episodes,
and a training run over them, do not depend on the number of workers.

Actions are checked here against the robots' action space before any worker steps (shape,
integer range or finite reals), so a bad one raises a ``ValueError`` or ``TypeError`` and every
worker's batch is unchanged. An error inside a worker is raised again here with its type and message. The processes start with ``forkserver`` (as SB3's ``SubprocVecEnv``: safe after
torch has started its threads); ``close()`` ends them, and they end by themselves when this
process does (``coopfdi_env._lifeline``).
"""

from __future__ import annotations

import multiprocessing as mp
import numbers
import os
import traceback
from collections.abc import Callable

import numpy as np
from gymnasium import spaces

from coopfdi_env._lifeline import die_with_parent

from .batched import per_team

__all__ = ["WorkerBatch"]


def _worker(remote, parent, factory: Callable, count: int, owner_pid: int) -> None:
    die_with_parent(owner_pid)
    parent.close()
    try:
        batch = factory(count)
    except Exception as exc:  # noqa: BLE001 - the builder's error goes back to the caller
        remote.send(("error", (type(exc), str(exc), traceback.format_exc())))
        remote.close()
        return
    remote.send(("ok", (batch.n_robots, list(batch.agents), batch.single_observation_space, batch.single_action_space)))
    while True:
        try:
            cmd, args = remote.recv()
        except EOFError:
            break
        if cmd == "close":
            remote.close()
            break
        try:
            if cmd == "reset":
                out = batch.reset(*args)
            elif cmd == "step":
                out = batch.step(args)
            elif cmd == "records":
                out = batch.records(args)
            elif cmd == "action_masks":
                out = batch.action_masks()
            elif cmd == "seed_states":
                out = batch.seed_states()
            elif cmd == "set_seed_states":
                out = batch.set_seed_states(args)
            else:
                raise ValueError(f"unknown command {cmd!r}")
            remote.send(("ok", out))
        except Exception as exc:  # noqa: BLE001 - raised again in the caller
            remote.send(("error", (type(exc), str(exc), traceback.format_exc())))


def _result(remote):
    status, value = remote.recv()
    if status == "error":
        kind, message, trace = value
        if issubclass(kind, (ValueError, TypeError)):
            raise kind(message)
        raise RuntimeError(f"a batch worker failed:\n{trace}")
    return value


class WorkerBatch:
    """E teams over ``workers`` processes; see the module docstring."""

    def __init__(self, factory: Callable, num_envs: int, workers: int = 2, start_method: str = "forkserver"):
        for name, v in (("num_envs", num_envs), ("workers", workers)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if workers > num_envs:
            raise ValueError(f"workers: expected at most num_envs ({num_envs}) workers, got {workers}")
        if not callable(factory):
            raise TypeError(f"factory: expected a picklable callable factory(num_envs) -> batch, got {factory!r}")
        self.num_envs = int(num_envs)
        self.shares = [s.tolist() for s in np.array_split(np.arange(self.num_envs), int(workers))]
        ctx = mp.get_context(start_method)
        self._remotes, self._procs = [], []
        for share in self.shares:
            remote, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, remote, factory, len(share), os.getpid()), daemon=True)
            proc.start()
            child.close()
            self._remotes.append(remote)
            self._procs.append(proc)
        try:
            specs = [_result(r) for r in self._remotes]
        except BaseException:
            self.close()
            raise
        self.n_robots, self.agents, self.single_observation_space, self.single_action_space = specs[0]

    # ------------------------------------------------------------------ the batch interface
    def reset(self, seed=None, options=None):
        seeds, options = per_team(seed, options, self.num_envs)
        for remote, share in zip(self._remotes, self.shares):
            s = [seeds[k] for k in share]
            remote.send(("reset", (None if s[0] is None else s, [options[k] for k in share])))
        obs, infos = zip(*self._gather())
        return np.concatenate(obs), _merge(list(infos), [len(s) for s in self.shares])

    def step(self, actions):
        a = self._check(actions)
        for remote, share in zip(self._remotes, self.shares):
            remote.send(("step", a[share[0] : share[-1] + 1]))
        results = self._gather()
        obs, rewards, terms, truncs, infos = zip(*results)
        merged = _merge(list(infos), [len(s) for s in self.shares], list(obs))
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(terms), np.concatenate(truncs), merged

    def _check(self, actions) -> np.ndarray:
        """The actions checked against the robots' action space here, before any worker steps (a
        worker that raised while another stepped would leave the batch split in time)."""
        space, E, n = self.single_action_space, self.num_envs, self.n_robots
        a = np.asarray(actions)
        shape = (E, n, *space.shape)
        if a.shape != shape:
            raise ValueError(f"actions: expected shape {shape} (teams, robots, ...), got {a.shape}")
        if isinstance(space, spaces.Discrete):
            whole = np.issubdtype(a.dtype, np.integer) or (
                np.issubdtype(a.dtype, np.floating) and np.all(np.isfinite(a)) and np.all(a == np.round(a))
            )
            if not whole or np.any((a < space.start) | (a >= space.start + space.n)):
                raise ValueError(
                    f"actions: expected ints in [{space.start}, {space.start + space.n}), got {a.tolist()}"
                )
        elif not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise TypeError(f"actions: expected real numbers, got dtype {a.dtype}")
        elif not np.all(np.isfinite(a)):
            raise ValueError("actions: expected finite numbers, got NaN or inf")
        return a

    def action_masks(self) -> np.ndarray:
        """The batch's action masks (a batch of the option layer: ``TeamOptions.action_masks``)."""
        for remote in self._remotes:
            remote.send(("action_masks", None))
        return np.concatenate(self._gather())

    def seed_states(self) -> list[dict]:
        """Each team's generator of the next episodes' seeds (``TaskEnv.seed_states``)."""
        for remote in self._remotes:
            remote.send(("seed_states", None))
        return [state for part in self._gather() for state in part]

    def set_seed_states(self, states) -> None:
        if len(states) != self.num_envs:
            raise ValueError(f"states: expected one per team ({self.num_envs}), got {len(states)}")
        for remote, share in zip(self._remotes, self.shares):
            remote.send(("set_seed_states", [states[k] for k in share]))
        self._gather()

    def records(self, k: int):
        if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 0 <= k < self.num_envs:
            raise ValueError(f"k: expected a team index in [0, {self.num_envs}), got {k!r}")
        for remote, share in zip(self._remotes, self.shares):
            if k in share:
                remote.send(("records", k - share[0]))
                return _result(remote)

    def _gather(self) -> list:
        out, error = [], None
        for remote in self._remotes:  # every worker answers, even when one failed
            try:
                out.append(_result(remote))
            except Exception as exc:  # noqa: BLE001
                error = error or exc
        if error is not None:
            raise error
        return out

    def close(self) -> None:
        if not getattr(self, "_procs", None):
            return
        for remote in self._remotes:
            try:
                remote.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self._remotes, self._procs = [], []

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _merge(infos: list[dict], counts: list[int], obs: list | None = None) -> dict:
    """The workers' array infos as one batch's: arrays along the team axis; the ``final_*`` keys of
    the workers where a team ended, the others' filled (their observations and infos, flags False);
    ``final_records`` keyed by the batch's team index."""
    finals = obs is not None and any("_final_obs" in i for i in infos)  # (final_info itself has none)
    out: dict = {}
    for key in infos[0]:
        if key.startswith(("final", "_final")):
            continue
        out[key] = np.concatenate([i[key] for i in infos])
    if finals:
        out["_final_obs"] = np.concatenate(
            [i.get("_final_obs", np.zeros(c, dtype=bool)) for i, c in zip(infos, counts)]
        )
        out["final_obs"] = np.concatenate([i.get("final_obs", o) for i, o in zip(infos, obs)])
        out["final_info"] = _merge([i.get("final_info", i) for i in infos], counts)
        records, start = {}, 0
        for i, c in zip(infos, counts):
            for k, r in i.get("final_records", {}).items():
                records[start + k] = r
            start += c
        if records:
            out["final_records"] = records
    return out
