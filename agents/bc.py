"""Behaviour cloning of the forecast-driven planner into an SB3 policy: PPO's warm start.

The MPC planner (:mod:`agents.planner`) is a strong expert, and PPO from scratch spends
millions of steps relearning what it already does. Here the actor of a fresh PPO model is
first fitted to the planner's actions on its own rollouts (behaviour cloning, Pomerleau
1991; with ``dagger_rounds`` > 0 the student drives and the planner labels the states it
visits, DAgger, Ross et al. 2011), the critic is then fitted to the discounted returns of
those rollouts (so PPO's first advantages are not noise), and PPO fine-tunes from there.

Why our own and not HumanCompatibleAI's ``imitation``: its last release (1.0.1) pins
``gymnasium~=0.29`` and ``stable-baselines3~=2.2.1``, and this project runs gymnasium 1.x and
SB3 2.9; what is needed here (labels from a planner, an MSE fit of the actor's mean, a value
fit) is about a hundred lines over SB3's own policy API (``get_distribution``,
``predict_values``).

The labels come from two wrappers that :func:`agents.rollout.make_env` adds with
``expert=...``: :class:`PlannerExpert`, innermost, plans on the env's own full observation
(the forecast of the setup's predictor, before any ablation wrapper) and follows the velocity
actually applied; :class:`ExpertAction`, outermost, turns that velocity into the action the
policy would have to output, through the residual planner (a correction) and the goal frame
(a rotation) when the setup has them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from crowdnav_mif.agents.obs_wrappers import true_forecast
from crowdnav_mif.agents.planner import MPCPlanner

from crowdnav_mif.config import ConfigError, merge_config
from crowdnav_mif.io import atomic_write

#: ``bc`` keys of an agent config (agents.config); an empty ``bc`` means no warm start
BC_DEFAULTS: dict[str, Any] = {
    "episodes": 200,  # expert-driven episodes of the first data set
    "dagger_rounds": 0,  # rounds in which the student drives and the planner labels
    "dagger_episodes": 100,  # episodes per DAgger round
    "epochs": 30,  # passes over the (aggregated) data per fit
    "batch_size": 256,
    "learning_rate": 1.0e-3,
    "val_fraction": 0.1,  # episodes held out of the fit, for the reported validation error
    "value_epochs": 10,  # critic fit on the rollouts' discounted returns (0: none)
    # the actor's log std after cloning (SB3 starts at 0, std 1, which would drown the cloned
    # mean in PPO's first rollouts); None keeps what the fit left
    "log_std": -1.0,
    "planner": {},  # MPCPlanner keyword arguments of the expert (defaults: the benchmark's)
    # what the expert plans on: "forecast" (the setup's own forecast, the planner the policy
    # can match) or "truth" (the pedestrians' recorded future, the oracle's planner: a
    # privileged teacher; the student still sees only its own observation)
    "expert": "forecast",
}


def bc_config(config: Mapping[str, Any]) -> dict[str, Any] | None:
    """The resolved ``bc`` section of an agent config, or None when it is empty (no BC)."""
    user = config.get("bc") or {}
    if not user:
        return None
    cfg = merge_config(BC_DEFAULTS, user, where="agent config bc")
    for key in ("episodes", "epochs", "batch_size"):
        if not isinstance(cfg[key], int) or cfg[key] < 1:
            raise ConfigError(f"agent config 'bc.{key}' must be an integer >= 1, got {cfg[key]!r}")
    for key in ("dagger_rounds", "dagger_episodes", "value_epochs"):
        if not isinstance(cfg[key], int) or cfg[key] < 0:
            raise ConfigError(f"agent config 'bc.{key}' must be an integer >= 0, got {cfg[key]!r}")
    if not 0.0 <= float(cfg["val_fraction"]) < 1.0:
        raise ConfigError(f"agent config 'bc.val_fraction' must be in [0, 1), "
                          f"got {cfg['val_fraction']!r}")
    if not float(cfg["learning_rate"]) > 0.0:
        raise ConfigError(f"agent config 'bc.learning_rate' must be > 0, "
                          f"got {cfg['learning_rate']!r}")
    if cfg["expert"] not in ("forecast", "truth"):
        raise ConfigError(f"agent config 'bc.expert' must be 'forecast' or 'truth', "
                          f"got {cfg['expert']!r}")
    MPCPlanner(**dict(cfg["planner"]))  # bad planner keys fail here, in the parent
    return cfg


# --- labels -------------------------------------------------------------------------------


class PlannerExpert(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Puts the planner's velocity for each observation in ``info["expert_velocity"]`` [m/s].

    Wraps the env directly (below every observation wrapper), so the planner reads the
    env's own forecast; with ``truth`` it reads the pedestrians' recorded future instead
    (``env.unwrapped.true_future()``, the oracle's forecast: a privileged expert whose labels
    the student, which sees only its own forecast, learns to approach). After each step the
    planner's previous velocity (its smoothness term) is the velocity that was applied,
    whoever chose it.
    """

    def __init__(self, env: gym.Env, planner: Mapping[str, Any] | None = None,
                 truth: bool = False) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, planner=planner, truth=truth)
        super().__init__(env)
        self.planner = MPCPlanner(**dict(planner or {}))
        self.truth = bool(truth)

    def _label(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
        u = self.env.unwrapped
        pos = np.asarray(u.scene().robot_pos, float)
        if self.truth:
            obs = true_forecast(self.env, obs, pos, self.planner.f_shape)
        return dict(info, expert_velocity=self.planner.plan(obs, pos))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset env and planner; label the first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.planner.reset(self.env, truth=self.truth)
        return obs, self._label(obs, info)

    def step(self, action: Any):
        """Step; the planner follows the applied velocity; label the next observation."""
        u = self.env.unwrapped
        a = np.clip(np.asarray(action, np.float64).reshape(2), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(action)
        holonomic = u.config.get("action_type", "holonomic") == "holonomic"
        self.planner.prev = a * u.v_max if holonomic else np.asarray(u.scene().robot_vel, float)
        return obs, reward, terminated, truncated, self._label(obs, info)


def expert_action(env: gym.Env, velocity: np.ndarray) -> np.ndarray:
    """The action of the policy at the top of ``env``'s wrappers that realises ``velocity``.

    Through the residual planner (the correction from its own plan, in units of its range)
    and the goal frame (rotated into it, norm capped at 1) when the chain has them.
    """
    from crowdnav_mif.agents.obs_wrappers import GoalFrame
    from crowdnav_mif.agents.residual import ResidualPlanner

    chain, node = [], env
    while isinstance(node, gym.Wrapper):
        chain.append(node)
        node = node.env
    u = env.unwrapped
    v = np.asarray(velocity, np.float64).reshape(2)
    residual = next((w for w in chain if isinstance(w, ResidualPlanner)), None)
    if residual is not None:
        a = (v - residual.planned_velocity) / (residual.scale * u.v_max)
    else:
        a = np.asarray(u.velocity_to_action(v), np.float64)
    a = np.clip(a, -1.0, 1.0)
    frame = next((w for w in chain if isinstance(w, GoalFrame)), None)
    if frame is not None:
        c, s = frame.frame
        a = np.array([c * a[0] + s * a[1], -s * a[0] + c * a[1]])
        n = float(np.hypot(*a))
        a = a / n if n > 1.0 else a
    return a.astype(np.float32)


class ExpertAction(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Outermost: ``info["expert_action"]``, the planner's velocity as this policy's action."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)

    def _label(self, info: dict[str, Any]) -> dict[str, Any]:
        if "expert_velocity" not in info:
            raise RuntimeError("ExpertAction needs PlannerExpert below it (make_env expert=...)")
        return dict(info, expert_action=expert_action(self.env, info["expert_velocity"]))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; label the first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._label(info)

    def step(self, action: Any):
        """Step; label the next observation."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._label(info)


# --- demonstrations -----------------------------------------------------------------------


@dataclass
class Demonstrations:
    """Labelled states of finished episodes.

    Attributes:
        obs: observation entries, each (n, ...) float32, as the policy sees them.
        actions: the planner's action for each state, (n, action_dim) float32.
        returns: discounted return-to-go of each state under the driver's actions, (n,).
        episode: index of the state's episode, (n,) int64.
        successes: success flag of each episode, (n_episodes,) bool.
    """

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    returns: np.ndarray
    episode: np.ndarray
    successes: np.ndarray

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    def concat(self, other: Demonstrations) -> Demonstrations:
        """Both data sets (episode indices of ``other`` shifted after this one's)."""
        shift = len(self.successes)
        return Demonstrations(
            {k: np.concatenate([v, other.obs[k]]) for k, v in self.obs.items()},
            np.concatenate([self.actions, other.actions]),
            np.concatenate([self.returns, other.returns]),
            np.concatenate([self.episode, other.episode + shift]),
            np.concatenate([self.successes, other.successes]),
        )


def _returns(rewards: list[float], gamma: float) -> np.ndarray:
    out, g = np.zeros(len(rewards)), 0.0
    for i in range(len(rewards) - 1, -1, -1):
        g = rewards[i] + gamma * g
        out[i] = g
    return out


def collect(venv: Any, n_episodes: int, gamma: float,
            act: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None) -> Demonstrations:
    """Run ``venv`` (envs made with ``expert=...``) until ``n_episodes`` episodes finish.

    Args:
        venv: an SB3 VecEnv whose infos carry ``expert_action``.
        n_episodes: finished episodes to keep (episodes still running at the end are dropped).
        gamma: discount of the returns.
        act: the driver (batched observations -> actions); None: the planner drives.
    """
    n = venv.num_envs
    obs = venv.reset()
    labels = np.stack([info["expert_action"] for info in venv.reset_infos])
    bufs: list[list[tuple[dict[str, np.ndarray], np.ndarray, float]]] = [[] for _ in range(n)]
    rows: list[tuple[dict[str, np.ndarray], np.ndarray, float, int]] = []
    successes: list[bool] = []
    while len(successes) < n_episodes:
        actions = labels if act is None else np.asarray(act(obs), np.float32)
        nxt, rewards, dones, infos = venv.step(actions)
        for i in range(n):
            # copies: labels[i] is overwritten below, and obs rows may be views of a buffer
            bufs[i].append(({k: v[i].copy() for k, v in obs.items()}, labels[i].copy(),
                            float(rewards[i])))
            if dones[i] and len(successes) < n_episodes:
                ret = _returns([r for _, _, r in bufs[i]], gamma)
                ep = len(successes)
                rows += [(o, a, g, ep) for (o, a, _), g in zip(bufs[i], ret, strict=True)]
                successes.append(bool(infos[i].get("success", False)))
            if dones[i]:
                bufs[i] = []
                labels[i] = venv.reset_infos[i]["expert_action"]
            else:
                labels[i] = infos[i]["expert_action"]
        obs = nxt
    keys = rows[0][0].keys()
    return Demonstrations(
        {k: np.stack([r[0][k] for r in rows]).astype(np.float32) for k in keys},
        np.stack([r[1] for r in rows]).astype(np.float32),
        np.array([r[2] for r in rows]), np.array([r[3] for r in rows], np.int64),
        np.array(successes, bool),
    )


# --- fitting ------------------------------------------------------------------------------


def _batches(idx: np.ndarray, size: int, rng: np.random.Generator):
    perm = rng.permutation(idx)
    for i in range(0, len(perm), size):
        yield perm[i:i + size]


def _tensors(demos: Demonstrations, idx: np.ndarray, device: Any) -> dict[str, Any]:
    import torch

    return {k: torch.as_tensor(v[idx], device=device) for k, v in demos.obs.items()}


def _actor_mse(policy: Any, demos: Demonstrations, idx: np.ndarray) -> float:
    import torch

    if len(idx) == 0:
        return math.nan
    with torch.no_grad():
        mean = policy.get_distribution(_tensors(demos, idx, policy.device)).distribution.mean
        target = torch.as_tensor(demos.actions[idx], device=policy.device)
        return float(((mean - target) ** 2).sum(-1).mean())


def fit_actor(policy: Any, demos: Demonstrations, cfg: Mapping[str, Any], train: np.ndarray,
              rng: np.random.Generator) -> None:
    """Fit the actor's mean action to the labels (MSE), ``cfg["epochs"]`` passes."""
    import torch

    opt = torch.optim.Adam(policy.parameters(), lr=float(cfg["learning_rate"]))
    target_all = torch.as_tensor(demos.actions, device=policy.device)
    for _ in range(int(cfg["epochs"])):
        for b in _batches(train, int(cfg["batch_size"]), rng):
            mean = policy.get_distribution(_tensors(demos, b, policy.device)).distribution.mean
            loss = ((mean - target_all[b]) ** 2).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()


def fit_critic(policy: Any, demos: Demonstrations, cfg: Mapping[str, Any], train: np.ndarray,
               rng: np.random.Generator) -> float:
    """Fit the value head (not the shared features) to the returns; its final train MSE."""
    import torch

    params = list(policy.mlp_extractor.value_net.parameters()) + \
        list(policy.value_net.parameters())
    if not policy.share_features_extractor:
        params += list(policy.vf_features_extractor.parameters())
    opt = torch.optim.Adam(params, lr=float(cfg["learning_rate"]))
    returns = torch.as_tensor(demos.returns, dtype=torch.float32, device=policy.device)
    loss = torch.tensor(math.nan)
    for _ in range(int(cfg["value_epochs"])):
        for b in _batches(train, int(cfg["batch_size"]), rng):
            value = policy.predict_values(_tensors(demos, b, policy.device)).flatten()
            loss = ((value - returns[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.detach())


def split_episodes(demos: Demonstrations, val_fraction: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """State indices of the fit and of the held-out episodes."""
    n_ep = len(demos.successes)
    n_val = int(round(val_fraction * n_ep)) if n_ep > 1 else 0
    val_eps = rng.choice(n_ep, size=n_val, replace=False) if n_val else np.zeros(0, int)
    held = np.isin(demos.episode, val_eps)
    return np.flatnonzero(~held), np.flatnonzero(held)


# --- the warm start -----------------------------------------------------------------------


def _expert_venv(config: Mapping[str, Any], cfg: Mapping[str, Any], seed: int) -> Any:
    from crowdnav_mif.agents.config import obs_options
    from crowdnav_mif.agents.rollout import make_env
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    n = int(config["train"]["n_envs"])
    cls = SubprocVecEnv if n > 1 and config["train"]["vec_env"] != "dummy" else DummyVecEnv
    fn = partial(make_env, config["env_id"], config["env"], expert=dict(cfg["planner"]),
                 expert_truth=cfg["expert"] == "truth", **obs_options(config))
    return make_vec_env(fn, n_envs=n, seed=seed, vec_env_cls=cls)


def warm_start(model: Any, config: Mapping[str, Any], run_dir: str | Path,
               log: Callable[[str], None] = print) -> dict[str, Any] | None:
    """Clone the planner into ``model``'s policy as the agent config's ``bc`` says.

    Writes ``run_dir/bc.json`` (data sizes, the planner's success on its own rollouts, the
    actor's MSE on fit and held-out episodes after each round) and returns the same dict;
    None (and nothing written) when the config has no ``bc``. The rollouts use seeds
    disjoint from PPO's (``seed + 10_000``) on the training split.
    """
    import torch

    cfg = bc_config(config)
    if cfg is None:
        return None
    seed = int(config["seed"])
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    policy, gamma = model.policy, float(config["ppo"]["gamma"])
    venv = _expert_venv(config, cfg, seed + 10_000)
    rounds: list[dict[str, Any]] = []
    try:
        demos = collect(venv, int(cfg["episodes"]), gamma)
        train, val = split_episodes(demos, float(cfg["val_fraction"]), rng)
        for r in range(int(cfg["dagger_rounds"]) + 1):
            if r:
                student = partial(_deterministic, model)
                more = collect(venv, int(cfg["dagger_episodes"]), gamma, act=student)
                n_old = len(demos)
                demos = demos.concat(more)
                train = np.concatenate([train, n_old + np.arange(len(more))])
            driven = more.successes if r else demos.successes
            fit_actor(policy, demos, cfg, train, rng)
            rounds.append({
                "round": r, "states": len(demos), "fit_states": int(len(train)),
                "driver_success": float(driven.mean()),
                "fit_mse": _actor_mse(policy, demos, train),
                "val_mse": _actor_mse(policy, demos, val),
            })
            log(f"bc round {r}: {len(demos)} states, actor MSE fit "
                f"{rounds[-1]['fit_mse']:.4f} / held-out {rounds[-1]['val_mse']:.4f}")
        value_mse = fit_critic(policy, demos, cfg, train, rng) if cfg["value_epochs"] else None
    finally:
        venv.close()
    if cfg["log_std"] is not None and hasattr(policy, "log_std"):
        with torch.no_grad():
            policy.log_std.fill_(float(cfg["log_std"]))
    report = {"config": cfg, "expert_success": rounds[0]["driver_success"], "rounds": rounds,
              "value_mse": value_mse}
    with atomic_write(Path(run_dir) / "bc.json", "w") as fh:
        fh.write(json.dumps(report, indent=2) + "\n")
    return report


def _deterministic(model: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
    action, _ = model.predict(obs, deterministic=True)
    return action
