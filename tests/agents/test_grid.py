"""The training grid (agents.grid): `benchmark --train` on Ray, then the script locally."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from crowdnav_mif.agents.grid import SETUP_CONFIG, GridOptions
from standin_env import STANDIN

from crowdnav_mif.cli import main

REPO = Path(__file__).resolve().parents[2]
TINY = ["--setups", "none", "--seeds", "0", "1", "--densities", "2", "--steps", "64", "--envs", "1",
        "--env-id", STANDIN, "--episodes", "2", "--baselines", "straight", "--ship", "ship",
        "--runs", "runs", "--out", "out", "--set", "ppo.n_steps=64", "--set",
        "ppo.batch_size=64", "--set", "ppo.n_epochs=1", "--set", "train.tensorboard=false",
        "--set", "goal_frame=false", "--set", "train.eval_freq=32", "--set",
        "train.n_eval_episodes=1", "--set", "ppo.policy_kwargs={net_arch: [16]}"]


def test_setups_name_shipped_configs():
    from crowdnav_mif.agents.config import resolve_config_path

    assert all(resolve_config_path(c).is_file() for c in SETUP_CONFIG.values())
    with pytest.raises(ValueError, match="unknown setup 'nope' \\(known: none, cv, "):
        GridOptions(setups=["nope"]).check()
    with pytest.raises(ValueError, match="eval_densities must be >= 1, got 0"):
        GridOptions(eval_densities=[3, 0]).check()


def test_train_grid_on_ray_then_resumed_locally(ray_session, standin_path, tmp_path,
                                                      monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # relative run and output paths: the driver's, on workers too
    assert main(["benchmark", "--train", *TINY, "--engine", "ray", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["engine"] == "ray"
    assert sorted(r["run"] for r in first["training"]) == ["ppo_none-d2-s0", "ppo_none-d2-s1"]
    assert [(r["policy"], r["episodes"]) for r in first["rows"]] == [
        ("straight", 2), ("PPO + none", 4)]
    assert (tmp_path / "ship" / "ppo_none-d2.zip").is_file()
    cells = sorted(p.name for p in (tmp_path / "out" / "cells").glob("*.json"))
    assert len(cells) == 3
    # the local engine on the same folders: the same keys
    assert main(["benchmark", "--train", *TINY, "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "finished earlier: ppo_none-d2-s0 (64 steps)" in out  # not trained again
    assert sorted(p.name for p in (tmp_path / "out" / "cells").glob("*.json")) == cells
    again = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert json.dumps(again["rows"]) == json.dumps(first["rows"])


def test_mode_flags_are_checked(capsys):
    assert main(["benchmark", "--planners", "cv", "--train"]) == 1
    assert "--planners does not apply to --train" in capsys.readouterr().err
    assert main(["benchmark", "--seeds", "1"]) == 1
    assert "--seeds needs --train" in capsys.readouterr().err


def test_training_resources_come_from_the_config():
    from crowdnav_mif.agents.grid import training_resources

    def res(**over):
        cfg = {"train": {"n_envs": 4, "vec_env": "subproc", "torch_threads": 1},
               "ppo": {"device": "cpu"}}
        for key, value in over.items():
            part, name = key.split("__")
            cfg[part][name] = value
        return training_resources({"config": cfg})

    assert (res().num_cpus, res().num_gpus, res().gpu_if_present) == (4.0, 0.0, False)
    assert res(train__vec_env="dummy").num_cpus == 1.0
    assert res(train__vec_env="dummy", train__torch_threads=3).num_cpus == 3.0
    assert res(ppo__device="cuda:0").num_gpus == 1.0
    auto = res(ppo__device="auto")
    assert auto.num_gpus == 0.0 and auto.gpu_if_present
