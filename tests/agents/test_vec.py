"""ShardedVecEnv: env i behaves exactly as env i of a DummyVecEnv over the same functions."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from crowdnav_mif.agents.rollout import make_env
from crowdnav_mif.agents.vec import LeanDummyVecEnv, ShardedVecEnv
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv
from standin_env import STANDIN

# the stand-in env (tests/agents/standin_env.py): workers find it through PYTHONPATH
FN = partial(make_env, STANDIN, {"observation": {"predictor": "cv"}, "density": 2})


def _rollout(venv, steps: int = 40) -> list:
    rng = np.random.default_rng(0)
    out = [venv.reset()]
    for _ in range(steps):
        obs, rew, done, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(
            np.float32))
        out.append((obs, rew, done, [i.get("success") for i in infos],
                    [("terminal_observation" in i) for i in infos]))
    return out


def _same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_sharded_equals_dummy_step_for_step(standin_path) -> None:
    ref = make_vec_env(FN, n_envs=5, seed=7, vec_env_cls=DummyVecEnv)
    got = make_vec_env(FN, n_envs=5, seed=7, vec_env_cls=ShardedVecEnv,
                       vec_env_kwargs={"n_workers": 2})
    try:
        assert got.shards == [(0, 2), (2, 5)] or got.shards == [(0, 3), (3, 5)]
        _same(_rollout(ref), _rollout(got))
        assert got.get_attr("v_max") == ref.get_attr("v_max")
        assert got.get_attr("k", indices=[4]) == [ref.get_attr("k", indices=[4])[0]]
        assert got.env_is_wrapped(DummyVecEnv) == [False] * 5
        assert got.has_attr("cfg") and not got.has_attr("no_such_attribute")
        got.set_attr("v_max", 0.5, indices=[1, 3])
        assert got.get_attr("v_max") == [1.2, 0.5, 1.2, 0.5, 1.2]
    finally:
        ref.close()
        got.close()


def test_lean_dummy_equals_dummy_infos_included(standin_path) -> None:
    """Without the deep copy: the same observations, rewards, dones and whole info dicts."""
    ref = make_vec_env(FN, n_envs=3, seed=5, vec_env_cls=DummyVecEnv)
    got = make_vec_env(FN, n_envs=3, seed=5, vec_env_cls=LeanDummyVecEnv)
    rng = np.random.default_rng(1)
    try:
        _same(ref.reset(), got.reset())
        ends = 0
        for _ in range(60):
            a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
            (o1, r1, d1, i1), (o2, r2, d2, i2) = ref.step(a), got.step(a)
            _same((o1, r1, d1), (o2, r2, d2))
            assert i2 is not got.buf_infos  # a new list: the next step cannot rewrite it
            for x, y in zip(i1, i2, strict=True):
                _same({k: v for k, v in x.items() if k != "episode"},
                      {k: v for k, v in y.items() if k != "episode"})
            ends += int(d1.sum())
        assert ends > 0  # auto-reset and terminal_observation were exercised
    finally:
        ref.close()
        got.close()


def test_worker_errors_reach_the_parent_with_their_type(standin_path) -> None:
    venv = ShardedVecEnv([FN, FN], n_workers=2)
    try:
        with pytest.raises(AttributeError):
            venv.env_method("no_such_method")
        venv.reset()  # the workers survive an error
    finally:
        venv.close()


def test_bad_sizes_are_rejected() -> None:
    with pytest.raises(ValueError, match="ShardedVecEnv needs >= 1 env and worker"):
        ShardedVecEnv([], n_workers=2)
