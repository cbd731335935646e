"""The Ray engine against the local one: same records, resume, failed cells, missing extra.

One local Ray (2 CPUs, no dashboard: the ``ray_session`` fixture of tests/conftest.py)
serves every test that asks for it. Under CI (.ci/run sets CROWDNAV_MIF_REQUIRE_RAY=1) a
missing Ray is a failure, not a skip.
"""

from __future__ import annotations

import json
import sys

import pytest
from crowdnav_mif.agents.benchmark import baseline_cell, cell_key, model_cell, run_grid
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.train import train
from standin_env import STANDIN

from crowdnav_mif.cli import main
from crowdnav_mif.engine import RAY_MISSING, Engine, EngineError, GridError

RAY = Engine("ray")


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    cfg = load_agent_config(overrides={
        "name": "ppo_none", "env_id": STANDIN,
        "env": {"observation": {"predictor": "none"}, "density": 2},
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [16]}},
        "train": {"total_timesteps": 64, "n_envs": 1, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "eval_freq": 0},
    })
    return train(cfg, out_dir=tmp_path_factory.mktemp("engine_runs")).final_model


def _cells(model):
    return [baseline_cell("orca", 2, 2, STANDIN, record_trajectories=1),
            model_cell(model, 2, record_trajectories=1)]


def test_ray_gives_the_records_of_the_local_pool(ray_session, tiny_model, standin_path):
    cells = _cells(tiny_model)
    local = run_grid(cells, workers=2, progress=False)
    remote = run_grid(cells, progress=False, engine=RAY)
    for a, b in zip(local, remote, strict=True):
        for key in ("cell", "records", "summary", "trajectories", "data"):  # NaN == NaN here
            assert json.dumps(a[key], sort_keys=True) == json.dumps(b[key], sort_keys=True)
    assert [len(r["records"]) for r in remote] == [2, 2]


def test_an_interrupted_ray_grid_resumes_from_its_finished_cells(
        ray_session, tiny_model, standin_path, tmp_path, monkeypatch):
    import crowdnav_mif.agents.benchmark as bench

    cells = _cells(tiny_model)
    store = bench._store

    def store_then_stop(cache, res):
        store(cache, res)
        raise KeyboardInterrupt  # Ctrl-C right after the first cell was written

    monkeypatch.setattr(bench, "_store", store_then_stop)
    with pytest.raises(KeyboardInterrupt):
        run_grid(cells, progress=False, cache=tmp_path, engine=RAY)
    monkeypatch.setattr(bench, "_store", store)
    kept = {p.stem: json.loads(p.read_text()) for p in tmp_path.glob("*.json")}
    assert len(kept) == 1
    done = run_grid(cells, progress=False, cache=tmp_path, engine=RAY)
    by_key = {cell_key(r["cell"]): r for r in done}
    (key, first), = kept.items()
    assert by_key[key]["wall_s"] == first["wall_s"]  # reused, not run again
    assert sorted(p.stem for p in tmp_path.glob("*.json")) == sorted(by_key)
    local = run_grid(cells, workers=1, progress=False, cache=tmp_path)  # same keys as local
    assert [r["wall_s"] for r in local] == [r["wall_s"] for r in done]


@pytest.mark.parametrize("engine", [None, RAY], ids=["local", "ray"])
def test_a_raising_cell_is_reported_and_the_others_are_kept(
        ray_session, standin_path, tmp_path, engine):
    good = baseline_cell("straight", 2, 2, STANDIN)
    bad = baseline_cell("orca", 2, 1, STANDIN, no_such_option=1)
    with pytest.raises(GridError, match=r"1 of 2 tasks failed; the other 1 finished and were "
                       r"kept \(details: .*failed.json\): \[orca x2 episodes 0\+1 key \w+\] "
                       r"TypeError: .*no_such_option"):
        run_grid([bad, good], workers=2, progress=False, cache=tmp_path, engine=engine)
    assert (tmp_path / f"{cell_key(good)}.json").is_file()
    (failed,) = json.loads((tmp_path / "failed.json").read_text())
    assert failed["cell"] == bad and "Traceback" in failed["traceback"]
    assert len(run_grid([good], progress=False, cache=tmp_path, engine=engine)) == 1
    assert not (tmp_path / "failed.json").exists()


def test_missing_ray_is_one_line_naming_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(EngineError, match=r"pip install 'crowdnav-mif\[ray\]'"):
        run_grid([baseline_cell("stay", 1, 1, STANDIN)], progress=False, engine=RAY)
    rc = main(["benchmark", "--models", "--baselines", "stay", "--episodes", "1",
               "--engine", "ray", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 1 and err == f"crowdnav-mif benchmark: error: {RAY_MISSING}\n"
    assert not (tmp_path / "cells").exists()  # refused before any cell or worker started
