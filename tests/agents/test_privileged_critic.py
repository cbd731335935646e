"""The asymmetric actor-critic: PrivilegedCosts and PrivilegedCriticPolicy (agents.features)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from crowdnav_mif.agents.rollout import make_env

ENV = "CrowdNavForum-v0"
CANDS = {"n_headings": 8, "speeds": [0.5, 1.0]}


def _env(predictor: str, **kw):
    cfg = {"density": 6, "observation": {"predictor": predictor, "forecast_mode": "online"}}
    return make_env(ENV, cfg, planner_costs=CANDS, privileged_costs=CANDS, **kw)


def test_privileged_costs_are_the_planner_costs_of_the_oracle_forecast() -> None:
    """With the oracle's forecast in the observation, the planner's costs of it and the
    privileged costs (the same terms against the recorded future) agree; with a constant-
    velocity forecast they differ where pedestrians turn or stop."""
    oracle, cv = _env("oracle"), _env("cv")
    rng = np.random.default_rng(0)
    seen = differs = 0
    for env in (oracle, cv):
        obs, _ = env.reset(seed=4)
        for _ in range(60):
            assert obs["privileged_costs"].shape == (2 * 17,)
            if env is oracle:
                np.testing.assert_allclose(obs["privileged_costs"], obs["planner_costs"],
                                           atol=1e-6)
                seen += bool(obs["privileged_costs"].any())
            else:
                differs += not np.allclose(obs["privileged_costs"], obs["planner_costs"],
                                           atol=1e-3)
            obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            if term or trunc:
                obs, _ = env.reset()
    assert seen >= 10 and differs >= 5, (seen, differs)


def test_privileged_costs_need_no_forecast_module() -> None:
    env = make_env(ENV, {"density": 6, "observation": {"predictor": "none"}},
                   privileged_costs=CANDS, goal_frame=True)
    obs, _ = env.reset(seed=1)
    assert "forecast" not in obs and obs["privileged_costs"].shape == (34,)
    for _ in range(30):
        obs, *_ = env.step(np.array([1.0, 0.0], np.float32))
    assert np.all((obs["privileged_costs"] >= 0) & (obs["privileged_costs"] <= 1))


def _tiny_config(**over):
    from crowdnav_mif.agents.config import load_agent_config

    cfg = {"env": {"density": 3, "observation": {"predictor": "cv", "forecast_mode": "online"}},
           "features": {"type": "attention", "kwargs": {"hidden": 8, "heads": 2}},
           "privileged_critic": CANDS, "planner_costs": CANDS,
           "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
           "train": {"total_timesteps": 64, "n_envs": 1, "vec_env": "dummy",
                     "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
                     "eval_freq": 0}}
    cfg.update(over)
    return load_agent_config("ppo_cv", overrides=cfg)


def test_the_actor_never_reads_the_privileged_entry_and_the_critic_does(tmp_path) -> None:
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import obs_options
    from crowdnav_mif.agents.features import ActorView, PrivilegedCriticPolicy
    from crowdnav_mif.agents.train import train
    from stable_baselines3.common.utils import obs_as_tensor

    res = train(_tiny_config(), out_dir=tmp_path, log=lambda m: None)
    model, meta = load_model(res.final_model)  # the pickle-free loader rebuilds the class
    policy = model.policy
    assert isinstance(policy, PrivilegedCriticPolicy) and res.timesteps == 64
    assert isinstance(policy.pi_features_extractor, ActorView)
    assert "privileged_costs" not in policy.pi_features_extractor.view_keys
    assert obs_options(meta["config"])["privileged_costs"] == CANDS
    env = make_env(ENV, meta["config"]["env"], **obs_options(meta["config"]))
    obs, _ = env.reset(seed=3)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    batch["privileged_costs"][1] = np.random.default_rng(0).uniform(
        0, 1, batch["privileged_costs"].shape[1])
    with torch.no_grad():
        t = obs_as_tensor(batch, policy.device)
        mean = policy.get_distribution(t).distribution.mean
        value = policy.predict_values(t).flatten()
    assert torch.equal(mean[0], mean[1])  # actions: the privileged entry changes nothing
    assert not torch.isclose(value[0], value[1])  # values: the critic reads it


def test_privileged_critic_config_errors() -> None:
    from crowdnav_mif.agents.safe_load import policy_class_of

    from crowdnav_mif.config import ConfigError

    with pytest.raises(ValueError, match="privileged_critic needs ppo.policy 'MultiInputPolicy'"):
        policy_class_of({"ppo": {"policy": "MlpPolicy"}, "privileged_critic": {}})
    with pytest.raises((ConfigError, TypeError), match="n_headingz"):
        make_env(ENV, {"density": 1, "observation": {"predictor": "none"}},
                 privileged_costs={"n_headingz": 8})


def test_a_privileged_critic_policy_is_labelled_as_such() -> None:
    from crowdnav_mif.agents.benchmark import model_label
    from crowdnav_mif.agents.config import load_agent_config

    cfg = load_agent_config("ppo_bc_costs_cv_privileged")
    assert model_label(cfg, "cv") == "BC + PPO + cv, privileged critic"
    assert model_label(cfg, "cv", timesteps=0) == "BC only + cv"  # the clone: no PPO update
    assert model_label(load_agent_config("ppo_bc_costs_cv"), "cv") == "BC + PPO + cv"
    teacher = load_agent_config("ppo_bc_costs_mif_wlstm_teacher")
    assert model_label(teacher, "mif-wlstm", timesteps=0) == "BC only + mif-wlstm, truth teacher"
    assert model_label(teacher, "mif-wlstm") == \
        "BC + PPO + mif-wlstm, truth teacher, privileged critic"
