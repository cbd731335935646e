"""crowdnav-mif runs-status: the state of a folder of training runs, read from their files."""

from __future__ import annotations

from pathlib import Path

from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.train import train
from standin_env import STANDIN, for_standin

from crowdnav_mif.cli import main


def _cfg(steps: int, seed: int = 0):
    cfg = load_agent_config("ppo_none", overrides={
        "env_id": STANDIN, "env": {"density": 1}, "seed": seed,
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [8]}},
        "train": {"total_timesteps": steps, "n_envs": 1, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "checkpoint_freq": 64,
                  "eval_freq": 64, "n_eval_episodes": 1},
    })
    for_standin(cfg)
    return cfg


def test_status_rows_say_steps_budget_finished_and_the_curve(tmp_path, capsys):
    train(_cfg(128), out_dir=tmp_path)
    cfg = _cfg(128, seed=1)
    train(cfg, out_dir=tmp_path)
    # seed 1 is given a larger budget afterwards: it is not finished
    cfg2 = {**cfg, "train": {**cfg["train"], "total_timesteps": 256}}
    import json

    (tmp_path / "ppo_none-d1-s1" / "config.json").write_text(json.dumps(cfg2, default=str))
    assert main(["runs-status", str(tmp_path)]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["run"] for r in rows] == ["ppo_none-d1-s0", "ppo_none-d1-s1"]
    assert [(r["steps"], r["budget"], r["finished"]) for r in rows] == [
        (128, 128, True), (128, 256, False)]
    assert all(r["evals"] == 2 and r["best_at"] in (64, 128) for r in rows)
    assert main(["runs-status", str(tmp_path), "--markdown"]) == 0
    table = capsys.readouterr().out
    assert "| ppo_none-d1-s1 | 128 / 256 | no |" in table
    # what a later machine needs: the finished run's final model, the other's newest checkpoint
    assert main(["runs-status", str(tmp_path), "--files"]) == 0
    files = {str(p.relative_to(tmp_path)) for p in map(Path, capsys.readouterr().out.split())}
    assert {"ppo_none-d1-s0/final.zip", "ppo_none-d1-s0/best/best_model.zip",
            "ppo_none-d1-s0/config.json", "ppo_none-d1-s0/eval/evaluations.npz",
            "ppo_none-d1-s1/checkpoints/ckpt_128_steps.zip"} <= files
    assert not any(f.startswith("ppo_none-d1-s0/checkpoints") for f in files)
    assert "ppo_none-d1-s1/final.zip" not in files
    # a run kept without its models and checkpoints (as under results/) still reads finished
    run = tmp_path / "ppo_none-d1-s0"
    for z in [run / "final.zip", run / "best" / "best_model.zip", *run.glob("checkpoints/*")]:
        z.unlink()
    assert main(["runs-status", str(tmp_path)]) == 0
    first = json.loads(capsys.readouterr().out.splitlines()[0])
    assert (first["steps"], first["budget"], first["finished"]) == (128, 128, True)


def test_a_broken_config_is_named_and_an_empty_folder_says_so(tmp_path, capsys):
    assert main(["runs-status", str(tmp_path)]) == 1
    assert "no run directories" in capsys.readouterr().err
    run = tmp_path / "ppo_none-d1-s0"
    run.mkdir()
    (run / "config.json").write_text("{not json")
    assert main(["runs-status", str(tmp_path)]) == 1
    assert "ppo_none-d1-s0/config.json" in capsys.readouterr().err
