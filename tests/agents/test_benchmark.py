"""The benchmark grid on the stand-in env: 2 episodes per cell, process pool, outputs."""

from __future__ import annotations

import json

import pytest
from crowdnav_mif.agents.benchmark import (
    baseline_cell,
    check_same_episodes,
    model_cell,
    pooled_rows,
    run_cell,
    run_grid,
    write_outputs,
)
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.paired import read_table
from crowdnav_mif.agents.train import train

from crowdnav_mif.cli import main


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    from standin_env import STANDIN

    out = tmp_path_factory.mktemp("bench_runs")
    models = []
    for pred in ("none", "mif-wlstm"):
        cfg = load_agent_config(overrides={
            "name": f"ppo_{pred}", "env_id": STANDIN,
            "env": {"observation": {"predictor": pred}, "density": 2},
            "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                    "policy_kwargs": {"net_arch": [16]}},
            "train": {"total_timesteps": 128, "n_envs": 1, "vec_env": "dummy",
                      "progress_bar": False, "tensorboard": False, "eval_freq": 0},
        })
        models.append(train(cfg, out_dir=out).final_model)
    return models


def _cells(models, env_id):
    cells = [baseline_cell(b, 2, 2, env_id, record_trajectories=1) for b in ("straight", "orca")]
    return cells + [model_cell(m, 2, record_trajectories=1) for m in models]


def test_cells_are_pure_and_json_able(tiny_models, standin_path):
    cell = _cells(tiny_models, standin_path)[2]
    assert cell["label"] == "PPO + none" and cell["density"] == 2
    assert cell["env"]["split"] == "test"
    json.dumps(cell)
    a, b = run_cell(cell), run_cell(json.loads(json.dumps(cell)))
    assert a["records"] == b["records"] and a["summary"] == b["summary"]
    json.dumps({k: v for k, v in a.items() if k != "cell"})


def test_grid_in_a_process_pool_writes_tables_and_plots(tiny_models, standin_path, tmp_path):
    cells = _cells(tiny_models, standin_path)
    results = run_grid(cells, workers=2, progress=False)
    assert [r["cell"]["label"] for r in results] == [c["label"] for c in cells]
    assert check_same_episodes(results)
    rows = pooled_rows(results)
    assert [r["policy"] for r in rows] == ["straight", "orca", "PPO + none", "PPO + mif-wlstm"]
    assert all(r["episodes"] == 2 for r in rows)
    paths = write_outputs(results, tmp_path)
    md = paths["markdown"].read_text()
    assert "success % [95% CI]" in md and "same episodes (seeds, starts, goals): yes" in md
    assert paths["episodes_csv"].name == "episodes.csv.gz"
    assert len(read_table(paths["episodes_csv"])) == 8
    assert paths["rates_plot"].stat().st_size > 1000
    assert paths["trajectories_plot"].stat().st_size > 1000


def test_check_same_episodes_detects_a_mismatch(tiny_models, standin_path):
    a = run_cell(baseline_cell("straight", 2, 2, standin_path))
    b = run_cell(baseline_cell("orca", 2, 2, standin_path, seed_start=7))
    assert not check_same_episodes([a, b])


def test_two_models_of_one_row_are_refused_before_any_cell_runs(tiny_models, tmp_path):
    import shutil

    copy = tmp_path / "copy" / tiny_models[0].name
    copy.parent.mkdir()
    shutil.copy(tiny_models[0], copy)  # the same label, training seed and density: one row
    cells = [model_cell(tiny_models[0], 2), model_cell(copy, 2), model_cell(tiny_models[1], 2)]
    with pytest.raises(ValueError, match="would share the row 'PPO \\+ none'") as err:
        run_grid(cells, workers=1, progress=False, cache=tmp_path / "cache")
    assert str(copy) in str(err.value) and str(tiny_models[0]) in str(err.value)
    assert not any((tmp_path / "cache").glob("*.json"))  # nothing ran
    # one model in episode chunks is one row, as before
    run_grid([model_cell(tiny_models[0], 1), model_cell(tiny_models[0], 1, seed_start=1)],
             workers=1, progress=False)


def test_cli_benchmark_json(tiny_models, standin_path, tmp_path, capsys):
    argv = ["benchmark", "--models", str(tiny_models[0].parent.parent), "--baselines",
            "straight", "--densities", "2", "--episodes", "2", "--workers", "1",
            "--env-id", standin_path, "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {r["policy"] for r in doc["rows"]} == {"straight", "PPO + none", "PPO + mif-wlstm"}
    # a folder of run folders: one model per run (its checkpoints are not extra seeds)
    assert all(r["episodes"] == 2 for r in doc["rows"])
    assert (tmp_path / "results.md").is_file()


def test_demo_compares_shipped_policies_and_records_a_gif(tiny_models, standin_path, tmp_path):
    import shutil

    from crowdnav_mif.agents.demo import run_demo, shipped_policies

    ship = tmp_path / "policies"
    ship.mkdir()
    for m in tiny_models:
        name = read_name(m)
        shutil.copy(m, ship / f"{name}.zip")
    assert len(shipped_policies(ship)) == 2
    doc = run_demo(tmp_path / "demo", episodes=2, density=2, baselines=("straight",),
                   workers=1, policy_dir=ship, planners=())
    assert [r["policy"] for r in doc["rows"]] == ["straight", "PPO + none", "PPO + mif-wlstm"]
    assert (tmp_path / "demo" / "demo_comparison.md").is_file()
    assert doc["gif"]["frames"] >= 2
    assert (tmp_path / "demo" / "ppo_mif_wlstm.gif").stat().st_size > 100
    # the rule: the shown row's first successful seed of the table's episodes
    g = doc["gif"]
    assert g["policy"] == "PPO + mif-wlstm"
    from crowdnav_mif.agents.benchmark import model_cell, run_cell

    model = next(m for m in shipped_policies(ship)
                 if model_cell(m, 1)["observation"] == "mif-wlstm")
    recs = run_cell(model_cell(model, 2))["records"]
    wins = [r["seed"] for r in recs if r["success"]]
    assert g["seed"] == (wins[0] if wins else 0) and g["success"] == bool(wins)
    assert f"episode seed {g['seed']}" in g["rule"]
    assert g["rule"] in (tmp_path / "demo" / "demo_comparison.md").read_text()


def test_demo_shows_the_planner_first_by_its_rule(tiny_models, standin_path, tmp_path):
    from crowdnav_mif.agents.demo import run_demo

    doc = run_demo(tmp_path, episodes=3, density=2, baselines=("straight", "stay"),
                   workers=1, policy_dir=None, planners=())
    assert doc["gif"]["policy"] == "straight"  # no planner or PPO row: the first row
    doc = run_demo(tmp_path, episodes=3, density=2, baselines=("straight", "stay"),
                   workers=1, policy_dir=None, planners=(), show="stay")
    assert doc["gif"]["success"] is False
    assert doc["gif"]["rule"] == ("stay, episode seed 0: it reaches the goal on none of test "
                                  "seeds 0-2")


def read_name(model):
    from crowdnav_mif.agents.artifact import read_metadata

    return read_metadata(model)["config"]["name"]
