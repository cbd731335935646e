"""Training that survives Ctrl-C, SIGTERM and half-written files."""

from __future__ import annotations

import os
import re
import signal

import numpy as np
import pytest
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.train import (
    TrainingInterrupted,
    checkpoint_path,
    latest_checkpoint,
    load_evaluations,
    read_curve,
    save_model_atomic,
    train,
)
from stable_baselines3.common.callbacks import BaseCallback
from standin_env import STANDIN, for_standin


def _cfg(**train_over):
    tr = {"total_timesteps": 256, "n_envs": 1, "vec_env": "dummy", "progress_bar": False,
          "tensorboard": False, "checkpoint_freq": 128, "eval_freq": 128,
          "n_eval_episodes": 1, **train_over}
    cfg = load_agent_config("ppo_cv", overrides={
        "env_id": STANDIN, "env": {"observation": {"predictor": "cv"}, "density": 1},
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [8]}},
        "train": tr,
    })
    for_standin(cfg)
    return cfg


class _StopAt(BaseCallback):
    """Interrupts training once ``steps`` are done: Ctrl-C, or SIGTERM to this process."""

    def __init__(self, steps: int, how: str = "ctrl-c") -> None:
        super().__init__()
        self.steps, self.how = steps, how

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.steps:
            if self.how == "sigterm":
                os.kill(os.getpid(), signal.SIGTERM)
            else:
                raise KeyboardInterrupt
        return True


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_interrupt_saves_a_checkpoint_and_resume_says_so(tmp_path, how):
    cfg = _cfg()
    with pytest.raises(TrainingInterrupted, match=r"interrupted at 100 steps; checkpoint saved"):
        train(cfg, out_dir=tmp_path, callback=_StopAt(100, how))
    run = tmp_path / "ppo_cv-d1-s0"
    ckpt = checkpoint_path(run, 100)
    assert latest_checkpoint(run) == ckpt and ckpt.is_file()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handler restored
    said = []
    res = train(cfg, out_dir=tmp_path, resume=True, log=said.append)
    assert res.resumed_from == ckpt and res.timesteps >= 256
    assert said == [f"resumed from {ckpt} (100 steps)"]


def test_resume_with_nothing_to_resume_says_so(tmp_path):
    said = []
    res = train(_cfg(total_timesteps=64, eval_freq=0), out_dir=tmp_path, resume=True,
                log=said.append)
    assert res.resumed_from is None
    from crowdnav_mif.agents.artifact import read_metadata

    assert read_metadata(res.final_model)["data_source"] is None  # the stand-in has no crowd
    assert said == [f"--resume: no checkpoint in {tmp_path / 'ppo_cv-d1-s0' / 'checkpoints'}; "
                    "starting from 0 steps"]


def test_half_written_newest_checkpoint_falls_back_with_a_warning(tmp_path):
    cfg = _cfg()
    res = train(cfg, out_dir=tmp_path)
    run = res.run_dir
    good = latest_checkpoint(run)
    torn = checkpoint_path(run, 999_999)
    torn.write_bytes(good.read_bytes()[:5000])  # a kill during a non-atomic save
    npz = run / "eval" / "evaluations.npz"
    npz.write_bytes(npz.read_bytes()[:100])  # likewise the curve
    with pytest.raises(ValueError, match=re.escape(f"unreadable evaluations file {npz}")):
        read_curve(run)
    said = []
    cfg2 = {**cfg, "train": {**cfg["train"], "total_timesteps": 384}}
    res2 = train(cfg2, out_dir=tmp_path, resume=True, log=said.append)
    assert res2.resumed_from == good
    assert said[0].startswith(f"warning: skipping invalid checkpoint {torn}: ")
    assert said[1] == f"resumed from {good} (256 steps)"
    assert said[2].startswith(f"warning: unreadable evaluations file {npz}: ")
    assert said[2].endswith("the learning curve restarts")
    assert load_evaluations(npz)["timesteps"].tolist() == [384]  # rewritten, readable


def test_all_checkpoints_invalid_starts_from_zero_and_says_why(tmp_path):
    run = tmp_path / "ppo_cv-d1-s0"
    bad = checkpoint_path(run, 64)
    bad.parent.mkdir(parents=True)
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    said = []
    res = train(_cfg(total_timesteps=64, eval_freq=0), out_dir=tmp_path, resume=True,
                log=said.append)
    assert res.resumed_from is None and said[0].startswith(f"warning: skipping invalid "
                                                           f"checkpoint {bad}")
    assert said[1].startswith("--resume: no valid checkpoint in")


def test_checkpoint_writes_are_atomic(tmp_path):
    class Failing:
        def save(self, fh):
            fh.write(b"PK partial")
            raise KeyboardInterrupt  # killed half-way through

    target = tmp_path / "ckpt_1_steps.zip"
    target.write_bytes(b"previous")
    with pytest.raises(KeyboardInterrupt):
        save_model_atomic(Failing(), target)
    assert target.read_bytes() == b"previous" and os.listdir(tmp_path) == [target.name]


def test_load_evaluations_rejects_inconsistent_arrays(tmp_path):
    npz = tmp_path / "evaluations.npz"
    np.savez(npz, timesteps=np.array([1, 2]), results=np.zeros((1, 2)),
             ep_lengths=np.zeros((2, 2)))
    with pytest.raises(ValueError, match=re.escape(
            f"unreadable evaluations file {npz}: ValueError: 'results' has 1 rows for 2")):
        load_evaluations(npz)


def test_resume_after_a_finished_run_continues_from_its_end(tmp_path):
    cfg = _cfg(total_timesteps=192, checkpoint_freq=128, eval_freq=0)
    res = train(cfg, out_dir=tmp_path)
    assert latest_checkpoint(res.run_dir) == checkpoint_path(res.run_dir, 192)
    said = []
    cfg2 = {**cfg, "train": {**cfg["train"], "total_timesteps": 256}}
    res2 = train(cfg2, out_dir=tmp_path, resume=True, log=said.append)
    assert said == [f"resumed from {checkpoint_path(res.run_dir, 192)} (192 steps)"]
    assert res2.timesteps == 256


def _lr_now(model) -> float:
    return float(model.policy.optimizer.param_groups[0]["lr"])


def test_linear_lr_schedule_decays_and_a_resumed_run_keeps_its_progress(tmp_path):
    """ppo.lr_schedule linear: the optimiser's lr falls with progress; a run interrupted
    half-way and resumed ends on the same lr as one uninterrupted run of that budget."""
    base = _cfg(total_timesteps=256, checkpoint_freq=128, eval_freq=0)
    base["ppo"] = {**base["ppo"], "lr_schedule": "linear", "lr_final_fraction": 0.1}
    whole = train(base, out_dir=tmp_path / "whole")
    from stable_baselines3 import PPO

    lr0 = float(base["ppo"]["learning_rate"])
    # SB3 sets the lr before each update from the progress after that rollout. The
    # checkpoint at 128 steps is written while the second of 4 rollouts of 64 steps is
    # collected, so it holds the first update's lr (progress 1 - 64/256 = 0.75); the end
    # holds the last one's (progress 0)
    m_mid = PPO.load(str(checkpoint_path(whole.run_dir, 128)))
    assert _lr_now(m_mid) == pytest.approx(lr0 * (0.1 + 0.9 * 0.75), rel=1e-6)
    m_whole = PPO.load(str(latest_checkpoint(whole.run_dir)))
    assert _lr_now(m_whole) == pytest.approx(lr0 * 0.1, rel=1e-6)

    half = {**base, "train": {**base["train"], "total_timesteps": 256}}
    with pytest.raises(TrainingInterrupted):
        train(half, out_dir=tmp_path / "split", callback=_StopAt(128))
    res = train(half, out_dir=tmp_path / "split", resume=True)
    m_split = PPO.load(str(latest_checkpoint(res.run_dir)))
    assert res.timesteps == 256
    assert _lr_now(m_split) == pytest.approx(_lr_now(m_whole), rel=1e-6)


def test_unknown_lr_schedule_is_rejected_naming_the_key():
    from crowdnav_mif.agents.config import ConfigError

    with pytest.raises(ConfigError, match="ppo.lr_schedule"):
        load_agent_config("ppo_none", assignments=["ppo.lr_schedule=cosine"])
