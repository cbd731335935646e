"""The example plug-in (examples/stand_still_predictor) installed and used through the CLI.

It is pip-installed (``--no-deps --target``) into a temp folder put on ``PYTHONPATH``, and
every command runs in a fresh ``python -m crowdnav_mif`` process: the name ``stand-still``
comes from the package's entry point, in the parent and in every spawn worker.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "stand_still_predictor"


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    """The folder the example is installed in (put on PYTHONPATH by :func:`_cli`)."""
    tmp = tmp_path_factory.mktemp("plugin")
    src = tmp / "src"
    shutil.copytree(EXAMPLE, src)  # setuptools writes build/ and egg-info/ beside the source
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--no-index", "--target", str(target), str(src)],
                   check=True, capture_output=True, text=True)
    return target


def _cli(target, *argv, timeout=300):
    env = dict(os.environ)  # now: with this test's isolated cache directory
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(target), env.get("PYTHONPATH")) if p)
    proc = subprocess.run([sys.executable, "-m", "crowdnav_mif", *argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def test_benchmark_runs_the_entry_point_plugin_on_two_spawn_workers(plugin_env, data_dir,
                                                                     tmp_path):
    code, out, err = _cli(
        plugin_env, "benchmark", "--models", "--baselines", "--planners", "none",
        "stand-still", "--densities", "3", "--episodes", "2", "--workers", "2",
        "--forecast-mode", "online", "--reference", "mpc + none", "--out", str(tmp_path),
        "--json")
    assert code == 0, err
    rows = {r["policy"]: r for r in json.loads(out)["rows"]}
    assert set(rows) == {"mpc + none", "mpc + stand-still"}
    assert rows["mpc + stand-still"]["episodes"] == 2
    doc = json.loads((tmp_path / "results.json").read_text())
    plug = next(p for p in doc["paired"] if p["policy"] == "mpc + stand-still")
    # holding every pedestrian where it was last seen is what "none" gives the planner
    assert (plug["pairs"], plug["only_this"], plug["only_reference"]) == (2, 0, 0)
    assert (tmp_path / "episodes.csv.gz").is_file() and (tmp_path / "why.csv.gz").is_file()


def test_module_class_name_and_cache_build_and_evaluate(plugin_env, data_dir, tmp_path):
    code, out, err = _cli(plugin_env, "evaluate", "mpc", "--predictor",
                          "stand_still_predictor:StandStill", "--episodes", "1", "--json")
    assert code == 0, err
    assert json.loads(out)["summary"]["episodes"] == 1
    code, out, err = _cli(plugin_env, "cache", "build", "--predictor", "stand-still",
                          "--split", "test", "--days", "05Sep", "--workers", "1",
                          "--no-progress", "--json")
    assert code == 0, err
    assert "stand-still-05Sep-test-" in out
    code, _, err = _cli(plugin_env, "benchmark", "--models", "--baselines", "--planners",
                        "stand_still_predictor:Missing", "--out", str(tmp_path))
    assert code == 1
    assert "--planners: predictor 'stand_still_predictor:Missing': module " \
        "'stand_still_predictor' has no 'Missing'" in err


def test_render_episode_with_the_plugin(plugin_env, data_dir, tmp_path):
    cfg = tmp_path / "env.yaml"
    cfg.write_text("observation:\n  forecast_mode: online\n")
    code, out, err = _cli(plugin_env, "render-episode", "--policy", "mpc", "--predictor",
                          "stand-still", "--config", str(cfg), "--every", "20",
                          "--out", str(tmp_path / "ep.gif"), "--json")
    assert code == 0, err
    assert (tmp_path / "ep.gif").stat().st_size > 1000


def test_ray_tasks_resolve_the_plugin(plugin_env, data_dir, tmp_path):
    pytest.importorskip("ray")
    code, out, err = _cli(
        plugin_env, "benchmark", "--models", "--baselines", "--planners", "stand-still",
        "--densities", "1", "--episodes", "1", "--workers", "2", "--engine", "ray",
        "--forecast-mode", "online", "--out", str(tmp_path), "--json", timeout=400)
    assert code == 0, err
    assert [r["policy"] for r in json.loads(out)["rows"]] == ["mpc + stand-still"]
