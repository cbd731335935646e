"""Training never overwrites a run, and a SIGKILL loses only the steps after the newest
checkpoint (issue 25)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from crowdnav_mif.agents.artifact import load_model, read_metadata
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.train import RunExistsError, checkpoint_path, checkpoints, train
from standin_env import STANDIN, for_standin

from crowdnav_mif.cli import main


def _cfg(**train_over):
    tr = {"total_timesteps": 128, "n_envs": 1, "vec_env": "dummy", "progress_bar": False,
          "tensorboard": False, "checkpoint_freq": 64, "eval_freq": 0, "n_eval_episodes": 1,
          **train_over}
    cfg = load_agent_config("ppo_cv", overrides={
        "env_id": STANDIN, "env": {"observation": {"predictor": "cv"}, "density": 1},
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [8]}},
        "train": tr,
    })
    return for_standin(cfg)


def _snapshot(run):
    return {p.relative_to(run).as_posix(): p.read_bytes() for p in sorted(run.rglob("*"))
            if p.is_file()}


def test_rerunning_a_finished_run_is_refused_and_leaves_it_unchanged(tmp_path):
    cfg = _cfg()
    res = train(cfg, out_dir=tmp_path)
    before = _snapshot(res.run_dir)
    with pytest.raises(RunExistsError, match=f"{res.run_dir} already holds a training run; "
                       "pass --resume to continue it or --overwrite to replace it"):
        train(cfg, out_dir=tmp_path)
    assert _snapshot(res.run_dir) == before


def test_the_cli_refuses_too_and_overwrite_replaces_the_run(tmp_path, capsys, standin_path):
    cfg = _cfg()
    res = train(cfg, out_dir=tmp_path)
    (tmp_path / "cfg.yaml").write_text(json.dumps(cfg))
    before = _snapshot(res.run_dir)
    args = ["train", str(tmp_path / "cfg.yaml"), "--out", str(tmp_path), "--json"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.strip() == (f"crowdnav-mif train: error: {res.run_dir} already holds a "
                           "training run; pass --resume to continue it or --overwrite to "
                           "replace it")
    assert _snapshot(res.run_dir) == before
    old = checkpoint_path(res.run_dir, 999_999)  # a stale checkpoint must not survive
    old.write_bytes(checkpoint_path(res.run_dir, 128).read_bytes())
    assert main([*args, "--overwrite"]) == 0
    assert not old.exists() and [p.name for p in checkpoints(res.run_dir)] == [
        "ckpt_128_steps.zip", "ckpt_64_steps.zip"]


def test_a_failed_start_is_not_a_run(tmp_path):
    cfg = _cfg()
    bad = {**cfg, "features": {"type": "nosuch", "kwargs": {}}}
    with pytest.raises(ValueError, match="unknown features.type"):
        train(bad, out_dir=tmp_path)
    train(cfg, out_dir=tmp_path)  # only config.json was there: not refused


_CHILD = """
import json, sys
from crowdnav_mif.agents.train import train
train(json.loads(sys.argv[1]), out_dir=sys.argv[2])
"""


def test_sigkill_during_training_resumes_from_the_newest_checkpoint(tmp_path, standin_path):
    """kill -9 mid-run (no handler runs), then --resume: the newest checkpoint, its steps."""
    cfg = _cfg(total_timesteps=1_000_000, checkpoint_freq=32)
    run = tmp_path / "ppo_cv-d1-s0"
    child = subprocess.Popen(  # the stand-in is on $PYTHONPATH (standin_path)
        [sys.executable, "-c", _CHILD, json.dumps(cfg), str(tmp_path)], stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while len(checkpoints(run)) < 3 and time.monotonic() < deadline:
            assert child.poll() is None, child.stderr.read().decode()[-2000:]
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    newest = checkpoints(run)[0]
    steps = int(newest.name.split("_")[1])
    assert steps >= 96 and read_metadata(newest)["timesteps"] == steps
    assert int(load_model(newest)[0].num_timesteps) == steps
    said: list[str] = []
    res = train({**cfg, "train": {**cfg["train"], "total_timesteps": steps + 64}},
                out_dir=tmp_path, resume=True, log=said.append)
    assert res.resumed_from == newest
    assert said[-1] == f"resumed from {newest} ({steps} steps)"
    assert res.timesteps == steps + 64
