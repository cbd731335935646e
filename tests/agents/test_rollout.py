"""The rollout layer: every caller (evaluate, benchmark, demo, render-episode) gives the same
episode record for the same seed, and saved models run with their observation options."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from crowdnav_mif.agents.benchmark import baseline_cell, model_cell, run_cell
from crowdnav_mif.agents.evaluate import evaluate_model
from crowdnav_mif.agents.rollout import load_policy, policy_setup, record_episode, run_episode

from crowdnav_mif.cli import main

POLICIES = Path(__file__).resolve().parents[2] / "agents" / "policies"
SYNTH: dict = {}


@pytest.fixture
def synthetic(monkeypatch: pytest.MonkeyPatch) -> None:
    """No data directory: the forum env replays the synthetic crowd."""
    monkeypatch.delenv("CROWDNAV_MIF_DATA", raising=False)


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], float) and math.isnan(a[k]):
            assert math.isnan(b[k]), k
        else:
            assert a[k] == b[k], k


def test_baseline_records_agree_between_benchmark_and_recording(tmp_path, synthetic):
    cell = baseline_cell("straight", 1, 2, env=SYNTH)
    res = run_cell(cell)
    bench = res["records"]
    # self-describing: the crowd travels in the cell result and in every record
    assert res["data"]["data_source"] == "synthetic" and res["data"]["data_dir"] == ""
    assert len(res["data"]["data_digest"]) == 64
    assert all({k: r[k] for k in res["data"]} == res["data"] for r in bench)
    setup = policy_setup("straight", cell["env"])
    for row in bench:
        rec, doc = record_episode(tmp_path / f"ep{row['seed']}.gif", setup, seed=row["seed"])
        _same(rec.as_row(), row)
        assert doc["frames"] == rec.steps + 1 and Path(doc["out"]).stat().st_size > 0
        assert rec.frames is None  # written, not kept


def test_frames_do_not_change_the_episode(synthetic):
    setup = policy_setup("random", SYNTH, seed=3)
    env = setup.make_env(render_mode="rgb_array")
    try:
        a = run_episode(env, setup.policy, 5, record_frames=True, frame_every=3)
        b = run_episode(env, setup.policy, 5)
    finally:
        env.close()
    _same(a.as_row(), b.as_row())
    assert a.frames is not None
    assert len(a.frames) == 1 + a.steps // 3 + (a.steps % 3 != 0)
    assert a.frames[0].ndim == 3 and b.frames is None


def test_unknown_policy_names_the_known_ones(capsys):
    assert main(["render-episode", "--policy", "nosuch", "--out", "x.gif"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == ("crowdnav-mif render-episode: error: unknown baseline 'nosuch' "
                   "(known: random, stay, straight, orca, mpc)")


@pytest.mark.realdata
def test_shipped_policy_same_record_in_every_caller(data_dir, tmp_path, monkeypatch):
    """evaluate, a benchmark cell, the demo's GIF and render-episode: one record."""
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(data_dir))
    model = POLICIES / "ppo_none-d3.zip"  # goal frame: the option a raw gym.make misses
    seed = 1
    (ev,), _ = evaluate_model(model, n_episodes=1, seed_start=seed)
    res = run_cell(model_cell(model, 1, seed_start=seed))
    (cell,) = res["records"]
    assert res["data"]["data_source"] == "edinburgh" == cell["data_source"]
    assert res["data"]["data_dir"] == str(Path(data_dir).resolve()) == cell["data_dir"]
    rec, doc = record_episode(tmp_path / "ep.gif", load_policy(model), seed=seed)
    _same(ev.as_row(), cell)
    _same(rec.as_row(), cell)
    from crowdnav_mif.agents.demo import record_gif

    gif = record_gif(model, tmp_path / "demo.gif", seed=seed)
    assert gif["frames"] == doc["frames"] and gif["success"] == rec.success
    out = tmp_path / "cli.gif"
    assert main(["render-episode", "--policy", str(model), "--seed", str(seed),
                 "--out", str(out), "--json"]) == 0
    assert out.stat().st_size > 0
    setup = load_policy(model)
    assert setup.obs_options["goal_frame"] is True and setup.env_config["split"] == "test"
    env = setup.make_env()
    try:
        obs, _ = env.reset(seed=seed)
        assert set(obs) == set(setup.policy.model.observation_space.spaces)
        assert np.isfinite(setup.policy.act(obs, env)).all()
    finally:
        env.close()
