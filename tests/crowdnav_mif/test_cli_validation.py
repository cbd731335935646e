"""Arguments are checked in the parent, before any worker starts: one line, non-zero exit."""

from __future__ import annotations

import pytest

from crowdnav_mif.cli import main

CASES = [
    (["benchmark", "--baselines", "nosuch"],
     "crowdnav-mif benchmark: error: --baselines: unknown name 'nosuch' "
     "(known: random, stay, straight, orca, mpc)"),
    (["benchmark", "--planners", "cvv"],
     "crowdnav-mif benchmark: error: --planners: unknown predictor 'cvv' (known: none, cv, ilm, "
     "ilstm, lm, lstm, mif-ilm, mif-wlstm, wlstm, oracle; or a package.module:Class, or an "
     "entry point of group crowdnav_mif.predictors)"),
    (["benchmark", "--planners", "no_such_module_x:P"],
     "crowdnav-mif benchmark: error: --planners: predictor 'no_such_module_x:P': cannot import "
     "module 'no_such_module_x': No module named 'no_such_module_x'"),
    (["benchmark", "--models", "--reference", "mpc + lstm"],
     "crowdnav-mif benchmark: error: --reference 'mpc + lstm': no such row (rows: stay, "
     "straight, orca)"),
    (["benchmark", "--episodes", "0"],
     "crowdnav-mif benchmark: error: --episodes must be >= 1, got 0"),
    (["benchmark", "--densities", "1", "0"],
     "crowdnav-mif benchmark: error: --densities must be >= 1, got 0"),
    (["benchmark", "--workers", "0"],
     "crowdnav-mif benchmark: error: --workers must be >= 1, got 0"),
    (["benchmark", "--planners", "none", "--predictor-config", "cv={}"],
     "crowdnav-mif benchmark: error: --predictor-config cv: no planner row of that predictor "
     "(--planners: none)"),
    (["eval-predictors", "--models", "nosuch"],
     "crowdnav-mif eval-predictors: error: --models: unknown name 'nosuch' (known: ilm, wlstm)"),
    (["eval-predictors", "--taus", "0"],
     "crowdnav-mif eval-predictors: error: --taus must be > 0.0, got 0.0"),
    (["eval-predictors", "--models", "wlstm", "--mif-config", "[1]"],
     "crowdnav-mif eval-predictors: error: --mif-config must be a JSON object, got '[1]'"),
    (["eval-predictors", "--models", "wlstm", "--mif-config", '{"tau": 2}'],
     "crowdnav-mif eval-predictors: error: --mif-config: key 'tau' is set by the evaluation "
     "(--taus, --imm, its NTI subsets, --models)"),
    (["train-lstm", "--epochs", "-1"],
     "crowdnav-mif train-lstm: error: --epochs must be >= 1, got -1"),
    (["train-wlstm", "--lr", "0"],
     "crowdnav-mif train-wlstm: error: --lr must be > 0.0, got 0.0"),
    (["evaluate", "straight", "--episodes", "0"],
     "crowdnav-mif evaluate: error: --episodes must be >= 1, got 0"),
    (["evaluate", "mpc", "--predictor", "nosuch"],
     "crowdnav-mif evaluate: error: --predictor: unknown predictor 'nosuch' (known: none, cv, "
     "ilm, ilstm, lm, lstm, mif-ilm, mif-wlstm, wlstm, oracle; or a package.module:Class, or "
     "an entry point of group crowdnav_mif.predictors)"),
    (["demo", "--episodes", "0"],
     "crowdnav-mif demo: error: --episodes must be >= 1, got 0"),
    (["render-episode", "--every", "0"],
     "crowdnav-mif render-episode: error: --every must be >= 1, got 0"),
]


@pytest.mark.parametrize(("argv", "message"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_arguments_fail_in_the_parent_with_one_line(argv, message, capsys, tmp_path,
                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert err.strip() == message
    assert list(tmp_path.iterdir()) == []  # nothing ran, nothing was written


def test_a_misspelt_set_key_is_one_line(capsys, tmp_path):
    assert main(["train", "ppo_cv", "--set", "env.densty=3", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert err.startswith("crowdnav-mif train: error: unknown key 'densty' in agent config env "
                          "(known keys: action_type, data, days, density,")
    assert list(tmp_path.iterdir()) == []


def test_library_modules_never_import_the_cli():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    bad = [str(p.relative_to(root)) for d in ("agents", "envs", "crowdnav_mif")
           for p in (root / d).rglob("*.py")
           if "cli" not in p.relative_to(root).parts[:2] and p.name != "__main__.py"
           and re.search(r"^\s*(from|import) crowdnav_mif\.cli", p.read_text(), re.M)]
    assert bad == []


def test_write_csv_and_markdown_table(tmp_path):
    from crowdnav_mif.io import markdown_table, write_csv

    path = write_csv(tmp_path / "a.csv", [{"a": 1}, {"a": 2, "b": 0.5}])
    assert path.read_text().splitlines() == ["a,b", "1,", "2,0.5"]
    assert write_csv(tmp_path / "e.csv", []).read_text() == ""
    assert markdown_table([{"x": 1.23456}]) == "| x |\n|---|\n| 1.235 |"


def test_sweep_preset_and_its_narrowing():
    from crowdnav_mif.agents.benchmark import SWEEP

    from crowdnav_mif.cli import build_parser
    from crowdnav_mif.cli.agents import _apply_sweep

    args = build_parser().parse_args(["benchmark", "--sweep"])
    _apply_sweep(args)
    assert args.densities == [1, 3, 6, 10]
    assert args.episodes_by_density == {1: 500, 3: 500, 6: 1000, 10: 1000}
    assert args.planners == SWEEP["planners"] == ["none", "cv", "lm", "lstm", "mif-ilm",
                                                  "mif-wlstm", "oracle"]
    assert (args.baselines, args.chunk, args.all_densities, args.out) == (
        ["stay", "straight", "orca"], 50, True, "results/benchmark/sweep")
    args = build_parser().parse_args(["benchmark", "--sweep", "--densities", "10",
                                      "--episodes", "50", "--planners", "cv", "--out", "x"])
    _apply_sweep(args)
    assert (args.episodes_by_density, args.planners, args.out) == ({10: 50}, ["cv"], "x")


def test_a_misspelt_mif_config_key_is_one_line(capsys, tmp_path):
    assert main(["eval-predictors", "--models", "wlstm", "--mif-config",
                 '{"backwrd_window": 5}', "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert err.startswith("crowdnav-mif eval-predictors: error: unknown key 'backwrd_window' in "
                          "--mif-config mif-wlstm (known keys: ")
    assert list(tmp_path.iterdir()) == []
