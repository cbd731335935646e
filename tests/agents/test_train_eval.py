"""CI-sized PPO (SB3-style budgets) on the stand-in env: train, save, resume, load, evaluate."""

from __future__ import annotations

import json
import zipfile

import pytest
from crowdnav_mif.agents.artifact import META_ENTRY, load_model, read_metadata
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.evaluate import evaluate_model
from crowdnav_mif.agents.train import latest_checkpoint, train

from crowdnav_mif.cli import main


def _ci_config(env_id: str, **train_over):
    from standin_env import for_standin

    tr = {"total_timesteps": 512, "n_envs": 2, "vec_env": "dummy", "progress_bar": False,
          "tensorboard": False, "checkpoint_freq": 256, "eval_freq": 256,
          "n_eval_episodes": 2, **train_over}
    cfg = load_agent_config("ppo_cv", overrides={
        "env_id": env_id, "env": {"observation": {"predictor": "cv"}, "density": 1},
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2,
                "policy_kwargs": {"net_arch": [16]}},
        "train": tr,
    })
    for_standin(cfg)
    return cfg


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    import os
    import sys

    from standin_env import HERE, STANDIN

    out = tmp_path_factory.mktemp("runs")
    cfg = _ci_config(STANDIN, vec_env="subproc")
    with pytest.MonkeyPatch.context() as mp:  # SubprocVecEnv workers import the stand-in
        mp.setenv("PYTHONPATH", os.pathsep.join([str(HERE), *sys.path]))
        return cfg, out, train(cfg, out_dir=out)


def test_train_saves_models_with_config_seed_and_revision(trained):
    cfg, out, res = trained
    assert res.timesteps >= 512 and res.final_model.is_file()
    assert res.run_dir == out / "ppo_cv-d1-s0"
    meta = read_metadata(res.final_model)
    assert meta["config"] == json.loads(json.dumps(cfg)) and meta["seed"] == 0
    assert len(meta["git_revision"]) >= 7
    with zipfile.ZipFile(res.final_model) as zf:
        assert META_ENTRY in zf.namelist()
    assert res.final_model.with_suffix(".json").is_file()
    assert res.best_model is not None and read_metadata(res.best_model)["selected_at"] > 0
    assert [r["timesteps"] for r in res.curve] == [256, 512]
    assert all(0.0 <= r["success_rate"] <= 1.0 for r in res.curve)
    assert latest_checkpoint(res.run_dir).name == "ckpt_512_steps.zip"


def test_resume_continues_from_the_newest_checkpoint(trained):
    cfg, out, _ = trained
    cfg2 = {**cfg, "train": {**cfg["train"], "total_timesteps": 768, "vec_env": "dummy"}}
    res = train(cfg2, out_dir=out, resume=True)
    assert res.timesteps == 768
    assert res.wall_s > 0
    assert [r["timesteps"] for r in res.curve] == [256, 512, 768]  # curve kept across runs


def test_load_and_evaluate_round_trip_needs_only_the_zip(trained):
    _, _, res = trained
    model, meta = load_model(res.final_model)
    assert meta["config"]["env"]["observation"]["predictor"] == "cv"
    recs, _ = evaluate_model(res.final_model, n_episodes=3, seed_start=5)
    assert [r.seed for r in recs] == [5, 6, 7]
    again, _ = evaluate_model(res.final_model, n_episodes=3, seed_start=5)
    assert [r.as_row() for r in recs] == [r.as_row() for r in again]  # deterministic


def test_cli_evaluate_json(trained, capsys):
    _, _, res = trained
    assert main(["evaluate", str(res.final_model), "--episodes", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"]["episodes"] == 2 and doc["seed"] == 0


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["evaluate", str(tmp_path / "nope.zip")]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f"crowdnav-mif evaluate: error: no model file at {tmp_path}/nope.zip"
    assert main(["train", "no_such_setup"]) == 1
    assert "config file not found" in capsys.readouterr().err


def test_pedestrian_set_extractor_trains_saves_and_loads(tmp_path):
    import numpy as np
    import torch
    from crowdnav_mif.agents.features import PedestrianSetExtractor
    from standin_env import STANDIN

    cfg = _ci_config(STANDIN, total_timesteps=128, eval_freq=0)
    cfg["features"] = {"type": "pedset", "kwargs": {"hidden": 8, "robot_hidden": 4}}
    res = train(cfg, out_dir=tmp_path)
    model, _ = load_model(res.final_model)
    ext = model.policy.features_extractor
    assert isinstance(ext, PedestrianSetExtractor) and ext.features_dim == 4 + 2 * 8
    assert ext.widths == {"pedestrians": 4, "forecast": 2}
    obs = {k: torch.as_tensor(np.stack([s.sample()] * 2)) for k, s in
           model.observation_space.spaces.items()}
    obs["pedestrians_mask"][0] = 0.0  # no pedestrian: features from the robot only
    out = ext(obs)
    assert out.shape == (2, 20) and torch.all(out[0, 4:] == 0)


def test_unknown_extractor_is_named(tmp_path):
    from standin_env import STANDIN

    cfg = _ci_config(STANDIN, eval_freq=0)
    cfg["features"] = {"type": "nosuch", "kwargs": {}}
    with pytest.raises(ValueError, match="unknown features.type 'nosuch'"):
        train(cfg, out_dir=tmp_path)


def test_drop_observations_removes_entries_for_training_and_evaluation(tmp_path):
    from standin_env import STANDIN

    cfg = _ci_config(STANDIN, total_timesteps=128, eval_freq=0)
    cfg["drop_observations"] = ["forecast"]
    res = train(cfg, out_dir=tmp_path)
    model, _ = load_model(res.final_model)
    assert "forecast" not in model.observation_space.spaces
    recs, _ = evaluate_model(res.final_model, n_episodes=1)
    assert len(recs) == 1
    cfg["drop_observations"] = ["belief"]
    with pytest.raises(ValueError, match="drop_observations: no entry 'belief'"):
        train(cfg, out_dir=tmp_path / "b")


def test_scaled_flat_extractor_divides_positions_only(tmp_path):
    import numpy as np
    import torch
    from standin_env import STANDIN

    cfg = _ci_config(STANDIN, total_timesteps=64, eval_freq=0)
    cfg["features"] = {"type": "scaled", "kwargs": {"pos_scale": 4.0}}
    model, _ = load_model(train(cfg, out_dir=tmp_path).final_model)
    ext = model.policy.features_extractor
    obs = {k: torch.ones((1, *s.shape)) for k, s in model.observation_space.spaces.items()}
    out = ext(obs)[0].numpy()
    # sorted keys: forecast (6, all /4), pedestrians (12: x, y /4; vx, vy), mask (3), robot (4)
    assert np.allclose(out[:6], 0.25)
    assert np.allclose(out[6:18].reshape(3, 4), [[0.25, 0.25, 1, 1]] * 3)
    assert np.allclose(out[18:21], 1.0)
    assert np.allclose(out[21:], [0.25, 0.25, 0.25, 1.0])
