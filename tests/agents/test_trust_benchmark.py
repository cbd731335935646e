"""The benchmark's trust rules: nothing overwritten, nothing validated late (issue 25)."""

from __future__ import annotations

import io
import json
import time
import zipfile

import fuzz_policies as fp
import pytest
from crowdnav_mif.agents.artifact import DIGEST_KEY, META_ENTRY
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.train import train

from crowdnav_mif.cli import main


def test_an_unknown_predictor_config_key_fails_in_the_parent(tmp_path, capsys):
    out = tmp_path / "b"
    t0 = time.perf_counter()
    code = main(["benchmark", "--baselines", "--planners", "mif-wlstm", "--predictor-config",
                 'mif-wlstm={"goal_slotz": 1}', "--episodes", "1", "--densities", "3",
                 "--out", str(out)])
    assert code == 1 and time.perf_counter() - t0 < 30
    err = capsys.readouterr().err.strip()
    assert err.startswith("crowdnav-mif benchmark: error: unknown key 'goal_slotz' in "
                          "--predictor-config mif-wlstm (known keys: "), err
    assert not out.exists()  # no cell, no failed.json


def _bench(out, baselines, env_id, *extra):
    return main(["benchmark", "--baselines", *baselines, "--env-id", env_id, "--densities",
                 "1", "--episodes", "1", "--workers", "1", "--trajectories", "0", "--models",
                 "--out", str(out), "--json", *extra])


def test_out_holding_another_grids_cells_is_refused(tmp_path, capsys, standin_path):
    out = tmp_path / "b"
    assert _bench(out, ["straight"], standin_path) == 0
    tables = (out / "results.json").read_bytes()
    assert _bench(out, ["straight"], standin_path) == 0  # the same grid: resumed, allowed
    capsys.readouterr()
    assert _bench(out, ["orca"], standin_path) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"crowdnav-mif benchmark: error: --out {out} holds another grid's "
                          f"results (1 cells in {out / 'cells'} that this grid does not have")
    assert (out / "results.json").read_bytes() == tables  # unchanged
    assert _bench(out, ["orca"], standin_path, "--overwrite") == 0
    assert json.loads((out / "results.json").read_text())["pooled"][0]["policy"] == "orca"


@pytest.fixture(scope="module")
def digestless_model(tmp_path_factory):
    """A small trained model whose metadata lacks the network digest (a pre-digest zip)."""
    from standin_env import STANDIN

    d = tmp_path_factory.mktemp("runs")
    cfg = load_agent_config(overrides={
        "name": "ppo_none", "env_id": STANDIN, "env": {"density": 1},
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [8]}},
        "train": {"total_timesteps": 32, "n_envs": 1, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "eval_freq": 0,
                  "checkpoint_freq": 0},
    })
    final = train(cfg, out_dir=d).final_model
    blob = final.read_bytes()
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        meta = json.loads(zf.read(META_ENTRY))
    meta.pop(DIGEST_KEY)
    old = d / "old.zip"
    old.write_bytes(fp.replace_entry(blob, META_ENTRY, json.dumps(meta).encode()))
    return old


def test_trust_pickle_reaches_the_benchmark_workers(tmp_path, capsys, standin_path,
                                                    digestless_model):
    args = ["benchmark", "--baselines", "--models", str(digestless_model), "--episodes", "1",
            "--densities", "1", "--workers", "2", "--trajectories", "0", "--json"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 1
    assert "records no digest of 'policy.pth'" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "b"), "--trust-pickle"]) == 0
    from crowdnav_mif.agents.safe_load import trust_pickle_default

    assert not trust_pickle_default()  # the flag held for that command only
