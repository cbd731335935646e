"""The forecast-swap ablation: the held forecast and the command's cells (synthetic crowd)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from crowdnav_mif.agents.obs_wrappers import ForecastFeatures, HeldForecast, closest_approach
from crowdnav_mif.agents.rollout import make_env

ENV = "CrowdNavForum-v0"
SYNTH_CV = {"density": 3, "observation": {"predictor": "cv", "forecast_mode": "online"}}
#: a CI-sized training run on the synthetic crowd
TINY = {
    "env": {"density": 1, "observation": {"forecast_mode": "online"}},
    "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]}},
    "train": {"total_timesteps": 64, "n_envs": 2, "vec_env": "dummy", "progress_bar": False,
              "tensorboard": False, "checkpoint_freq": 0, "eval_freq": 0},
}


def _roll(env, steps: int = 5) -> dict:
    obs, _ = env.reset(seed=5)
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
        assert not (term or trunc)
    return obs


def test_held_forecast_keeps_every_pedestrian_in_place() -> None:
    env = make_env(ENV, SYNTH_CV, held_forecast=True, forecast_features=True)
    assert isinstance(env.env, ForecastFeatures) and isinstance(env.env.env, HeldForecast)
    k, n, h = env.env.k, env.env.n, env.env.h
    obs = _roll(env)
    assert env.observation_space.contains(obs)
    mask = obs["pedestrians_mask"] > 0.5
    assert mask.sum() >= 2
    now = obs["pedestrians"].reshape(k, 4)[:, :2]
    traj = obs["forecast"].reshape(k, n, h, 2)
    prob = obs["forecast_prob"].reshape(k, n)
    np.testing.assert_array_equal(traj[mask, 0], np.repeat(now[mask, None], h, axis=1))
    assert np.all(traj[mask, 1:] == 0) and np.all(traj[~mask] == 0)
    np.testing.assert_array_equal(prob[mask], np.tile([1.0, 0.0, 0.0], (mask.sum(), 1)))
    assert np.all(prob[~mask] == 0)
    # the closest-approach features are computed from the held forecast (innermost wrapper)
    feats = obs["forecast_approach"].reshape(k, n, 4)
    i = int(np.argmax(mask))
    held = np.concatenate([now[i][None], traj[i, 0]])
    gap, _ = closest_approach(held, obs["robot"][3:5], env.env.times, env.env.contact)
    assert feats[i, 0, 0] == pytest.approx(np.clip(gap, -1, 5) / 5, abs=1e-5)
    # the same episode without the wrapper: the cv forecast moves the walking pedestrians
    plain = _roll(make_env(ENV, SYNTH_CV))
    np.testing.assert_array_equal(plain["pedestrians"], obs["pedestrians"])
    moved = plain["forecast"].reshape(k, n, h, 2)[mask, 0, -1] - now[mask]
    assert np.abs(moved).max() > 0.5


def test_held_forecast_needs_a_forecast() -> None:
    with pytest.raises(ValueError, match="held_forecast needs a forecast"):
        make_env(ENV, {"observation": {"predictor": "none"}}, held_forecast=True)


@pytest.fixture(scope="module")
def tiny_cv_model(tmp_path_factory):
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.train import train

    cfg = load_agent_config("ppo_cv", overrides=TINY)
    return train(cfg, out_dir=tmp_path_factory.mktemp("runs")).final_model


def test_swapped_setup_sets_the_source(tiny_cv_model) -> None:
    from crowdnav_mif.agents.forecast_swap import swapped_setup

    own = swapped_setup(tiny_cv_model, "own", 1).make_env()
    assert own.unwrapped.config["observation"]["predictor"] == "cv"
    oracle = swapped_setup(tiny_cv_model, "oracle", 1).make_env()
    assert oracle.unwrapped.config["observation"]["predictor"] == "oracle"
    assert oracle.observation_space == own.observation_space
    held = swapped_setup(tiny_cv_model, "held", 1).make_env()
    assert held.unwrapped.config["observation"]["predictor"] == "cv"
    chain, e = [], held
    while hasattr(e, "env"):
        chain.append(type(e).__name__)
        e = e.env
    assert "HeldForecast" in chain


def test_command_cells_match_the_evaluator_and_are_reused(tiny_cv_model, tmp_path, capsys):
    from crowdnav_mif.agents.evaluate import evaluate_model

    from crowdnav_mif.cli import main

    out = tmp_path / "swap"
    args = ["forecast-swap", str(tiny_cv_model), "--sources", "held", "oracle", "--density",
            "1", "--episodes", "3", "--out", str(out)]
    assert main(args) == 0
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["forecast in obs"] for r in rows] == ["own", "held", "oracle"]
    assert {r["episodes"] for r in rows} == {"3"}
    text = (out / "results.md").read_text()
    assert "| policy | own | held | oracle |" in text  # the success matrix
    own_pct = rows[0]["success % [95% CI]"].split(" [")[0]
    assert f"| {rows[0]['policy']} | {own_pct} |" in text
    # the own cell is the plain evaluation of the model on the same held-out episodes
    records, _ = evaluate_model(tiny_cv_model, n_episodes=3, env_overrides={"density": 1})
    cell = next((out / "cells").glob("*__own__d1__n3__s0__*.csv"))
    with open(cell, newline="") as fh:
        got = [(int(r["seed"]), int(r["steps"]), r["success"]) for r in csv.DictReader(fh)]
    assert got == [(r.seed, r.steps, str(r.success)) for r in records]
    capsys.readouterr()
    assert main(args) == 0
    assert "3 cells reused, 0 to run" in capsys.readouterr().err


def test_swap_refuses_a_policy_without_forecast(tmp_path) -> None:
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.forecast_swap import swapped_setup
    from crowdnav_mif.agents.train import train

    cfg = load_agent_config("ppo_none", overrides={
        "env": {"density": 1},
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [8]}},
        "train": {"total_timesteps": 32, "n_envs": 1, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
                  "eval_freq": 0},
    })
    model = train(cfg, out_dir=tmp_path).final_model
    with pytest.raises(ValueError, match="trained without a forecast"):
        swapped_setup(model, "oracle", 1)


def test_held_forecast_trains_and_is_labelled(tmp_path) -> None:
    """The ablation setup: a forecast layout without its information, trained and reloaded."""
    from crowdnav_mif.agents.benchmark import model_label
    from crowdnav_mif.agents.config import ConfigError, load_agent_config, obs_options
    from crowdnav_mif.agents.rollout import load_policy
    from crowdnav_mif.agents.train import train

    with pytest.raises(ConfigError, match="'held_forecast' must be true or false"):
        load_agent_config("ppo_cv", overrides={"held_forecast": "yes"})
    cfg = load_agent_config("ppo_cv", assignments=["held_forecast=true"], overrides=TINY)
    assert obs_options(cfg)["held_forecast"] is True
    assert "held_forecast" not in obs_options(load_agent_config("ppo_cv"))
    assert model_label(cfg, "cv") == "PPO + held"
    assert model_label(load_agent_config("ppo_cv"), "cv") == "PPO + cv"
    setup = load_policy(train(cfg, out_dir=tmp_path).final_model, {"split": "train"})
    env = setup.make_env()
    obs, _ = env.reset(seed=2)
    mask = obs["pedestrians_mask"] > 0.5
    prob = obs["forecast_prob"].reshape(len(mask), -1)
    assert np.all(prob[mask, 0] == 1.0) and np.all(prob[:, 1:] == 0)


def test_a_retrained_model_or_another_source_gets_its_own_cell(tiny_cv_model, tmp_path):
    """Cells are keyed by the model file's digest and the resolved source, not the run name:
    a model retrained under the same run name does not reuse the old model's episodes."""
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.forecast_swap import cell_key, cell_path, swapped_setup
    from crowdnav_mif.agents.train import train

    keys = {s: cell_key(tiny_cv_model, s, 1) for s in ("own", "held", "oracle", "mif-wlstm")}
    assert len(set(keys.values())) == 4
    assert cell_key(tiny_cv_model, "own", 1) == keys["own"]  # stable
    assert cell_key(tiny_cv_model, "own", 3) != keys["own"]  # another density
    # the swapped-in MIF-WLSTM runs its default config (no degraded goal-slot override)
    assert swapped_setup(tiny_cv_model, "mif-wlstm", 1).env_config["observation"][
        "predictor_config"] == {}
    longer = {**TINY, "train": {**TINY["train"], "total_timesteps": 128}}
    again = train(load_agent_config("ppo_cv", overrides=longer),
                  out_dir=tmp_path / "runs").final_model
    assert again.parent.name == tiny_cv_model.parent.name  # the same run name
    a = cell_path(tmp_path, tiny_cv_model, "own", 1, 3, 0)
    b = cell_path(tmp_path, again, "own", 1, 3, 0)
    assert a != b and a.name.rsplit("__", 1)[0].endswith("__own__d1__n3__s0")
