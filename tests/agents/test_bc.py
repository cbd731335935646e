"""Behaviour cloning of the planner (agents.bc) and the density curriculum (agents.curriculum)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from crowdnav_mif.agents.planner import MPCPlanner
from crowdnav_mif.agents.rollout import make_env

from crowdnav_mif.config import ConfigError

ENV = "CrowdNavForum-v0"
CV = {"density": 1, "observation": {"predictor": "cv", "forecast_mode": "online"}}


def _positions(env, act, seed: int, steps: int = 40) -> np.ndarray:
    obs, info = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(act(obs, info))
        out.append(np.asarray(env.unwrapped.scene().robot_pos, float))
        if term or trunc:
            break
    return np.array(out)


@pytest.mark.parametrize("goal_frame", [False, True])
def test_expert_labels_drive_the_planners_own_rollout(goal_frame: bool) -> None:
    """Acting on the labels (in the goal frame or not) is the planner's own rollout."""
    labelled = make_env(ENV, CV, expert={}, goal_frame=goal_frame)
    got = _positions(labelled, lambda obs, info: info["expert_action"], seed=5)
    plain, planner = make_env(ENV, CV), MPCPlanner()

    def mpc(obs, info):
        if not hasattr(mpc, "started"):
            planner.reset(plain)
            mpc.started = True
        return planner.act(obs, plain)

    want = _positions(plain, mpc, seed=5)
    assert len(got) == len(want) > 5
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_expert_labels_of_the_residual_on_its_own_planner_are_zero() -> None:
    env = make_env(ENV, CV, expert={}, residual={"scale": 0.5})
    obs, info = env.reset(seed=2)
    labels = [info["expert_action"]]
    for _ in range(20):
        obs, _, term, trunc, info = env.step(np.array([0.3, -0.2], np.float32))
        labels.append(info["expert_action"])
        if term or trunc:
            break
    assert np.abs(np.array(labels)).max() < 1e-5


def test_truth_expert_labels_are_the_oracle_planners_whatever_the_forecast() -> None:
    """``bc.expert: truth``: the expert plans on the recorded future, so on a CV-forecast env
    its labels are those of the planner reading the oracle's forecast, state by state (the
    same actions drive both envs); the CV planner's own labels differ where people turn."""
    def dense(predictor: str) -> dict:
        return {"density": 6, "observation": {"forecast_mode": "online", "predictor": predictor}}

    oracle = make_env(ENV, dense("oracle"), expert={})
    cv = make_env(ENV, dense("cv"), expert={}, expert_truth=True)
    cv_own = make_env(ENV, dense("cv"), expert={})
    rng = np.random.default_rng(3)
    infos = [env.reset(seed=7)[1] for env in (oracle, cv, cv_own)]
    seen = differs = 0
    for _ in range(60):
        np.testing.assert_allclose(infos[1]["expert_action"], infos[0]["expert_action"],
                                   atol=1e-5)
        differs += not np.allclose(infos[2]["expert_action"], infos[0]["expert_action"],
                                   atol=1e-3)
        seen += 1
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        steps = [env.step(action) for env in (oracle, cv, cv_own)]
        infos = [out[4] for out in steps]
        if any(out[2] or out[3] for out in steps):
            break
    assert seen > 20 and differs >= 3, (seen, differs)


def test_collect_keeps_each_states_own_label_and_return() -> None:
    from crowdnav_mif.agents.bc import _returns, collect
    from stable_baselines3.common.vec_env import DummyVecEnv

    assert _returns([1.0, 0.0, 2.0], 0.5) == pytest.approx([1.5, 1.0, 2.0])
    venv = DummyVecEnv([lambda: make_env(ENV, CV, expert={}, goal_frame=True)])
    venv.seed(3)
    demos = collect(venv, 2, gamma=0.9)
    venv.close()
    assert len(demos.successes) == 2 and set(np.unique(demos.episode)) == {0, 1}
    assert set(demos.obs) == set(make_env(ENV, CV).observation_space.spaces)
    # the same episode stepped by hand: its labels, observations and returns, state by state
    env = make_env(ENV, CV, expert={}, goal_frame=True)
    obs, info = env.reset(seed=3)
    labels, robots, rewards = [], [], []
    while True:
        labels.append(info["expert_action"])
        robots.append(obs["robot"])
        obs, reward, term, trunc, info = env.step(info["expert_action"])
        rewards.append(reward)
        if term or trunc:
            break
    first = demos.episode == 0
    np.testing.assert_array_equal(demos.actions[first], np.array(labels))
    np.testing.assert_array_equal(demos.obs["robot"][first], np.array(robots))
    np.testing.assert_allclose(demos.returns[first], _returns(rewards, 0.9))
    assert len(np.unique(demos.actions[first], axis=0)) > 1


def _tiny(tmp_path, **over):
    from crowdnav_mif.agents.config import load_agent_config

    cfg = {"env": CV, "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                              "policy_kwargs": {"net_arch": [32, 32]}},
           "train": {"total_timesteps": 0, "n_envs": 1, "vec_env": "dummy",
                     "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
                     "eval_freq": 0}}
    for k, v in over.items():
        cfg[k] = {**cfg.get(k, {}), **v} if isinstance(v, dict) and k in cfg else v
    return load_agent_config("ppo_cv", overrides=cfg)


def _planner_mse(model, cfg, seed: int) -> float:
    from crowdnav_mif.agents.bc import collect
    from crowdnav_mif.agents.config import obs_options
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: make_env(ENV, CV, expert={}, **obs_options(cfg))])
    venv.seed(seed)
    demos = collect(venv, 4, gamma=0.99)
    venv.close()
    pred, _ = model.predict(demos.obs, deterministic=True)
    return float(((pred - demos.actions) ** 2).sum(-1).mean())


def test_cloned_policy_reproduces_the_planner_on_new_episodes(tmp_path) -> None:
    """BC only (no PPO steps): the saved model acts as the planner on unseen episodes."""
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import obs_options
    from crowdnav_mif.agents.train import train
    from stable_baselines3 import PPO

    cfg = _tiny(tmp_path, bc={"episodes": 12, "epochs": 60, "value_epochs": 2})
    res = train(cfg, out_dir=tmp_path, log=lambda m: None)
    model, _ = load_model(res.final_model)
    untrained = PPO("MultiInputPolicy", make_env(ENV, CV, **obs_options(cfg)),
                    policy_kwargs={"net_arch": [32, 32]}, seed=0)
    cloned, before = _planner_mse(model, cfg, 99), _planner_mse(untrained, cfg, 99)
    report = json.loads((res.run_dir / "bc.json").read_text())
    assert report["rounds"][0]["states"] > 100 and report["expert_success"] > 0.5
    assert cloned < 0.1 and cloned < 0.25 * before, (cloned, before)
    assert res.timesteps == 0 and float(model.policy.log_std.detach().mean()) == pytest.approx(-1.0)


def test_bc_plus_ppo_saves_a_step0_checkpoint_and_reloads(tmp_path) -> None:
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import obs_options
    from crowdnav_mif.agents.rollout import SB3Policy, run_episode
    from crowdnav_mif.agents.train import checkpoint_path, train

    cfg = _tiny(tmp_path, bc={"episodes": 3, "epochs": 2, "value_epochs": 1,
                              "dagger_rounds": 1, "dagger_episodes": 2},
                train={"total_timesteps": 64})
    res = train(cfg, out_dir=tmp_path, log=lambda m: None)
    assert checkpoint_path(res.run_dir, 0).is_file() and res.timesteps == 64
    report = json.loads((res.run_dir / "bc.json").read_text())
    assert [r["round"] for r in report["rounds"]] == [0, 1]
    assert report["rounds"][1]["states"] > report["rounds"][0]["states"]
    records = []
    for _ in range(2):
        model, _ = load_model(res.final_model)
        env = make_env(ENV, CV, **obs_options(cfg))
        records.append(run_episode(env, SB3Policy(model), seed=7).as_row())
    assert records[0] == records[1]


def test_bc_config_errors_name_the_key() -> None:
    from crowdnav_mif.agents.config import load_agent_config

    with pytest.raises(ConfigError, match="unknown key 'episodez' in agent config bc"):
        load_agent_config("ppo_cv", overrides={"bc": {"episodez": 3}})
    with pytest.raises(ConfigError, match="'bc.epochs' must be an integer >= 1"):
        load_agent_config("ppo_cv", overrides={"bc": {"epochs": 0}})
    with pytest.raises(ConfigError,
                       match="'bc.expert' must be 'forecast' or 'truth', got 'oracle'"):
        load_agent_config("ppo_cv", overrides={"bc": {"expert": "oracle"}})
    with pytest.raises(ConfigError, match="'curriculum.densities' must be a list"):
        load_agent_config("ppo_cv", overrides={"curriculum": {"densities": [3, 0]}})


def test_curriculum_raises_the_density_on_the_standin_env(tmp_path, standin_path) -> None:
    from crowdnav_mif.agents.curriculum import DensityCurriculum
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: make_env(standin_path, {})] * 2)
    model = PPO("MultiInputPolicy", venv, n_steps=8, batch_size=8, seed=0)
    model.set_logger(configure(None, []))
    state = tmp_path / "curriculum.json"

    def run(cb, outcomes):
        for ok in outcomes:
            cb.update_locals({"dones": np.array([True, False]),
                              "infos": [{"success": ok}, {}]})
            cb.on_step()

    cb = DensityCurriculum([1, 3, 6], threshold=0.75, window=4, state_path=state)
    cb.init_callback(model)
    cb.on_training_start({}, {})
    assert venv.get_attr("cfg")[0]["density"] == 1
    run(cb, [True, False, False, True, True, True])  # windows 0.5, 0.5, 0.75 -> level up
    assert cb.density == 3 and all(c["density"] == 3 for c in venv.get_attr("cfg"))
    run(cb, [True, True, True])  # the window restarted: 3 episodes are not yet a window
    assert cb.density == 3
    again = DensityCurriculum([1, 3, 6], threshold=0.75, window=4, state_path=state)
    again.init_callback(model)
    venv.env_method("set_density", 1)
    again.on_training_start({}, {})  # a resumed run continues at the level reached
    assert again.density == 3 and venv.get_attr("cfg")[0]["density"] == 3
    assert json.loads(state.read_text())["history"][0] == {"timesteps": 0, "from": 1,
                                                           "success": 0.75}


def test_env_set_density_checks_its_value() -> None:
    env = make_env(ENV, CV)
    env.unwrapped.set_density(3)
    assert env.unwrapped.config["density"] == 3
    with pytest.raises(ConfigError, match="set_density 'density' must be an integer >= 1, got 0"):
        env.unwrapped.set_density(0)
    with pytest.raises(ConfigError, match=r"'density' must be an integer <= 50 \(overlaid"):
        env.unwrapped.set_density(51)
    with pytest.raises(ConfigError, match="'density' must be an integer >= 1, got 2.0"):
        env.unwrapped.set_density(2.0)
    assert env.unwrapped.config["density"] == 3


def test_planner_costs_see_a_pedestrian_on_the_way_to_the_goal() -> None:
    from crowdnav_mif.agents.obs_wrappers import PlannerCosts

    env = make_env(ENV, CV, planner_costs={}, goal_frame=True)
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.array([0.5, 0.0], np.float32))
    wrapper = env
    while not isinstance(wrapper, PlannerCosts):
        wrapper = wrapper.env
    sp = wrapper.env.observation_space
    crafted = {k: np.zeros(s.shape, np.float32) for k, s in sp.spaces.items()}
    crafted["robot"][:3] = [6.0, 0.0, 6.0]  # goal 6 m along +x
    k, n, h, _ = wrapper.env.unwrapped.builder.shapes["forecast"]
    crafted["pedestrians"][:4] = [1.5, 0.0, 0.0, 0.0]  # one standing pedestrian 1.5 m ahead
    crafted["pedestrians_mask"][0] = 1.0
    crafted["forecast"].reshape(k, n, h, 2)[0, 0] = [1.5, 0.0]
    crafted["forecast_prob"].reshape(k, n)[0, 0] = 1.0
    costs = wrapper._costs(crafted)["planner_costs"].reshape(2, -1)
    risk, prox = costs
    # index 0: stop; 1..16: 0.5 v_max at headings 0, 22.5, ... deg from the goal; 17..32: v_max
    # contact + margin 0.7 m: 0.8 m to go, first predicted contact on the 0.1 s plan grid at
    # 1.4 s (0.6 m/s) and 0.7 s (1.2 m/s): exp(-t / 1.5 s), halved
    assert risk[0] == 0.0
    assert risk[1] == pytest.approx(np.exp(-1.4 / 1.5) / 2, abs=1e-4)
    assert risk[17] == pytest.approx(np.exp(-0.7 / 1.5) / 2, abs=1e-4)
    assert risk[9] == 0.0 and risk[25] == 0.0  # walking away from it
    assert prox[17] > prox[25] and costs.min() >= 0.0 and costs.max() <= 1.0


def test_ci_sized_run_of_the_shipped_bc_setup(tmp_path) -> None:
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.train import train

    cfg = load_agent_config("ppo_bc_costs_cv", overrides={
        "env": {"density": 1, "observation": {"forecast_mode": "online"}},
        "features": {"type": "attention", "kwargs": {"hidden": 8, "heads": 2}},
        "bc": {"episodes": 2, "dagger_rounds": 1, "dagger_episodes": 1, "epochs": 1,
               "value_epochs": 1},
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        "train": {"total_timesteps": 64, "n_envs": 2, "progress_bar": False,
                  "tensorboard": False, "checkpoint_freq": 0, "eval_freq": 0}})
    res = train(cfg, out_dir=tmp_path, log=lambda m: None)
    model, meta = load_model(res.final_model)
    assert res.timesteps == 64 and meta["config"]["bc"]["episodes"] == 2
    assert model.observation_space["planner_costs"].shape == (2 * 97,)


def test_planner_costs_in_one_pass_equal_the_planners_weighted_costs() -> None:
    """PlannerCosts reads both forecast terms from one evaluation of the distances: they are
    bit for bit the costs of a risk-only and of a proximity-only planner."""
    from crowdnav_mif.agents.obs_wrappers import PlannerCosts

    env = make_env(ENV, {**CV, "density": 10}, planner_costs={"n_headings": 24,
                                                              "speeds": [0.25, 0.5, 0.75, 1.0]})
    wrapper = env
    while not isinstance(wrapper, PlannerCosts):
        wrapper = wrapper.env
    only = {"w_progress": 0.0, "w_smooth": 0.0, "n_headings": 24,
            "speeds": (0.25, 0.5, 0.75, 1.0)}
    risk = MPCPlanner(w_collision=1.0, w_proximity=0.0, **only)
    prox = MPCPlanner(w_collision=0.0, w_proximity=1.0, **only)
    obs, _ = env.reset(seed=2)
    risk.reset(env)
    prox.reset(env)
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(100):
        goal = np.asarray(obs["robot"][:2], float)
        pos = np.asarray(env.unwrapped.scene().robot_pos, float)
        cands = risk.candidates(goal)[:97]
        fut = risk.futures(obs)
        want = np.clip(np.concatenate([risk.costs(cands, goal, pos, *fut),
                                       prox.costs(cands, goal, pos, *fut)]), 0, 2) / 2
        np.testing.assert_array_equal(obs["planner_costs"], want.astype(np.float32))
        seen += bool(obs["planner_costs"].any())
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if term or trunc:
            obs, _ = env.reset()
            risk.reset(env)
            prox.reset(env)
    assert seen >= 20, seen  # pedestrians within reach: the terms were compared
