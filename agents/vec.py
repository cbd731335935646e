"""A vectorised env of worker processes that each step several envs: ``ShardedVecEnv``.

SB3's ``SubprocVecEnv`` runs one env per process, so on a 2-core machine either the envs
are few (the policy's forward pass is spent on a batch of 2, and every step is two pipe
round trips for little work) or the processes are many (16 processes on 2 cores, one pipe
round trip per env per step). ``DummyVecEnv`` batches the forward pass but steps every env
on one core. Here each of ``n_workers`` processes holds an SB3 ``DummyVecEnv`` over its
share of the envs: one message per worker per step, the envs stepped on all cores, and the
policy sees one batch of all envs (the layout of sample-factory's and EnvPool's workers,
without their dependencies). Auto-reset, ``terminal_observation`` and seeding are
``DummyVecEnv``'s (:class:`LeanDummyVecEnv`, which skips its deep copy of the infos), so
env ``i`` of a ``ShardedVecEnv`` behaves exactly as env ``i`` of a ``DummyVecEnv`` over the
same env functions (``tests/agents/test_vec.py``).
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)


def _serve(venv: Any, cmd: str, data: Any) -> Any:
    """One command of the parent on the worker's DummyVecEnv."""
    if cmd == "step":
        return venv.step(data)
    if cmd == "reset":
        # the parent's per-env seeds and options, where SB3's VecEnv.reset reads them
        venv._seeds, venv._options = list(data[0]), list(data[1])
        obs = venv.reset()
        return obs, list(venv.reset_infos)
    if cmd == "get_attr":
        return venv.get_attr(data[0], data[1])
    if cmd == "has_attr":
        return venv.has_attr(data)
    if cmd == "set_attr":
        return venv.set_attr(data[0], data[1], data[2])
    if cmd == "env_method":
        return venv.env_method(data[0], *data[1], indices=data[3], **data[2])
    if cmd == "is_wrapped":
        return venv.env_is_wrapped(data[0], data[1])
    if cmd == "spaces":
        return venv.observation_space, venv.action_space
    raise NotImplementedError(f"ShardedVecEnv worker: unknown command '{cmd}'")


class LeanDummyVecEnv(DummyVecEnv):
    """SB3's ``DummyVecEnv`` without the deep copy of the step's info dicts.

    ``DummyVecEnv.step_wait`` returns ``deepcopy(self.buf_infos)``, which guards its buffer
    against a caller that edits the dicts. Every env here returns a new info dict each step
    and the buffer entry is replaced on the next step, so a copy of the list is enough; the
    deep copy of 16 nested dicts was 6-7 % of a ``ppo_none`` rollout step. Everything else
    (auto-reset, ``terminal_observation``, seeding) is ``DummyVecEnv``'s.
    """

    def step_wait(self) -> VecEnvStepReturn:
        """``DummyVecEnv.step_wait`` with ``list(self.buf_infos)`` for its deep copy."""
        for i in range(self.num_envs):
            obs, self.buf_rews[i], terminated, truncated, info = self.envs[i].step(
                self.actions[i])
            self.buf_infos[i] = info
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.envs[i].reset()
            self._save_obs(i, obs)
        return (self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones),
                list(self.buf_infos))


def _worker(remote: Any, parent: Any, fns: CloudpickleWrapper) -> None:
    parent.close()
    venv = LeanDummyVecEnv(fns.var)
    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "close":
                venv.close()
                remote.send(None)
                break
            try:
                remote.send(("ok", _serve(venv, cmd, data)))
            except Exception as exc:  # noqa: BLE001  (re-raised in the parent, with its type)
                remote.send(("error", exc))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        remote.close()


def _stack(parts: Sequence[Any]) -> Any:
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return np.concatenate(parts)


class ShardedVecEnv(VecEnv):
    """``n_workers`` processes, each stepping a ``DummyVecEnv`` over a contiguous share.

    Args:
        env_fns: one function per env (as for SB3's vec envs); env i goes to the worker
            that holds index i (shares differ in size by at most one).
        n_workers: worker processes (capped at the number of envs).
        start_method: multiprocessing start method (default: forkserver where available).
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], n_workers: int = 2,
                 start_method: str | None = None) -> None:
        n = len(env_fns)
        if n < 1 or n_workers < 1:
            raise ValueError(f"ShardedVecEnv needs >= 1 env and worker, got {n} and {n_workers}")
        n_workers = min(int(n_workers), n)
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        bounds = np.linspace(0, n, n_workers + 1).round().astype(int)
        self.shards = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self.remotes, self.processes = [], []
        for a, b in self.shards:
            remote, work = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(work, remote, CloudpickleWrapper(
                env_fns[a:b])), daemon=True)
            proc.start()
            work.close()
            self.remotes.append(remote)
            self.processes.append(proc)
        self.waiting = self.closed = False
        obs_space, act_space = self._call_all("spaces", None)[0]
        super().__init__(n, obs_space, act_space)

    # --- messaging ------------------------------------------------------------------

    def _gather(self, workers: list[int]) -> list[Any]:
        """Every listed worker's reply; the first worker error is raised in the parent.

        All replies are read before raising, so the pipes stay in step.
        """
        replies = [self.remotes[w].recv() for w in workers]
        for status, value in replies:
            if status == "error":
                raise value
        return [value for _, value in replies]

    def _call_all(self, cmd: str, data: Any) -> list[Any]:
        for r in self.remotes:
            r.send((cmd, data))
        return self._gather(list(range(len(self.remotes))))

    def _by_shard(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """(worker, local indices) for each worker holding some of ``indices``, in order."""
        out: list[tuple[int, list[int]]] = []
        for i in self._get_indices(indices):
            w = next(j for j, (a, b) in enumerate(self.shards) if a <= i < b)
            if out and out[-1][0] == w:
                out[-1][1].append(i - self.shards[w][0])
            else:
                out.append((w, [i - self.shards[w][0]]))
        return out

    def _call_some(self, cmd: str, indices: VecEnvIndices, make: Callable[[list[int]], Any]):
        groups = self._by_shard(indices)
        for w, local in groups:
            self.remotes[w].send((cmd, make(local)))
        return [x for part in self._gather([w for w, _ in groups]) for x in part]

    # --- VecEnv API ---------------------------------------------------------------------

    def step_async(self, actions: np.ndarray) -> None:
        """Send each worker its share of the actions."""
        for r, (a, b) in zip(self.remotes, self.shards, strict=True):
            r.send(("step", actions[a:b]))
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        """Gather and concatenate the workers' step results (env order)."""
        self.waiting = False
        parts = self._gather(list(range(len(self.remotes))))
        obs, rews, dones, infos = zip(*parts, strict=True)
        return (_stack(obs), np.concatenate(rews), np.concatenate(dones),
                [i for part in infos for i in part])

    def reset(self) -> VecEnvObs:
        """Reset every env with the seeds and options set since the last reset."""
        for r, (a, b) in zip(self.remotes, self.shards, strict=True):
            r.send(("reset", (self._seeds[a:b], self._options[a:b])))
        parts = self._gather(list(range(len(self.remotes))))
        self.reset_infos = [i for _, infos in parts for i in infos]
        self._reset_seeds()
        self._reset_options()
        return _stack([o for o, _ in parts])

    def close(self) -> None:
        """Close every env and join the workers."""
        if self.closed:
            return
        if self.waiting:
            for r in self.remotes:
                r.recv()
        for r in self.remotes:
            try:
                r.send(("close", None))
                r.recv()
            except (EOFError, BrokenPipeError, OSError):
                pass
        for p in self.processes:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        for r in self.remotes:
            r.close()
        self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of each env (see SB3's VecEnv)."""
        return self._call_some("get_attr", indices, lambda loc: (attr_name, loc))

    def has_attr(self, attr_name: str) -> bool:
        """Whether every env has the attribute."""
        return all(self._call_all("has_attr", attr_name))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute in each env."""
        groups = self._by_shard(indices)
        for w, local in groups:
            self.remotes[w].send(("set_attr", (attr_name, value, local)))
        self._gather([w for w, _ in groups])

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of each env."""
        return self._call_some("env_method", indices,
                               lambda loc: (method_name, method_args, method_kwargs, loc))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        """Whether each env is wrapped with ``wrapper_class``."""
        return self._call_some("is_wrapped", indices, lambda loc: (wrapper_class, loc))
