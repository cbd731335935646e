"""Faults lose nothing (issue 25): killed workers and processes, full disks, lost Ray nodes.

Each scenario injects the fault for real (SIGKILL, ``ulimit -f``, a Ray node removed) and
then checks what is left: finished work kept, nothing half-written used or left behind, a
clear error naming the path, and a rerun equal to an undisturbed run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import fault_tasks
import pytest
from standin_env import STANDIN

from crowdnav_mif.cli import main
from crowdnav_mif.engine import TaskFailure, run_tasks

HERE = Path(__file__).resolve().parent
ENVS_TESTS = HERE.parent / "envs"


def _limited(script: str, blocks: int, *args: str, **env: str) -> subprocess.CompletedProcess:
    """``python -c script args`` with ``ulimit -f blocks`` (1 KiB blocks): a full disk."""
    return subprocess.run(
        ["bash", "-c", f'ulimit -f {blocks}; exec "$0" "$@"', sys.executable, "-c", script,
         *args], capture_output=True, text=True, env={**os.environ, **env}, timeout=300)


def test_a_killed_local_worker_loses_only_its_unfinished_tasks(standin_path):
    items = [("ok", i) for i in range(8)]
    items.insert(2, ("die", 99))
    got = dict(run_tasks(fault_tasks.square_or_die, items, workers=2))
    assert sorted(got) == list(range(len(items)))  # every task answered: value or failure
    lost = {i for i, v in got.items() if isinstance(v, TaskFailure)}
    assert 2 in lost and all("a worker process died" in got[i].error for i in lost)
    assert all(got[i] == items[i][1] ** 2 for i in got if i not in lost)
    rerun = [items[i] for i in sorted(lost) if items[i][0] == "ok"]
    assert [v for _, v in sorted(run_tasks(fault_tasks.square_or_die, rerun, workers=2))] == [
        n * n for _, n in rerun]


def _bench_args(out: Path, *extra: str) -> list[str]:
    return ["benchmark", "--baselines", "straight", "orca", "stay", "--env-id", STANDIN,
            "--densities", "1", "--episodes", "4", "--chunk", "1", "--workers", "1",
            "--trajectories", "0", "--models", "--out", str(out), "--json", *extra]


def _outputs(out: Path) -> dict[str, str]:
    from crowdnav_mif.io import open_text

    names = ("episodes.csv.gz", "results.json", "results.md")
    out_text = {}
    for n in names:
        with open_text(out / n) as fh:
            out_text[n] = fh.read()
    return out_text


def test_sigkill_mid_benchmark_then_rerun_equals_an_undisturbed_run(tmp_path, standin_path):
    out = tmp_path / "killed"
    child = subprocess.Popen([sys.executable, "-m", "crowdnav_mif", *_bench_args(out)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    cells = out / "cells"
    try:
        deadline = time.monotonic() + 120
        while len(list(cells.glob("*.json"))) < 3 and time.monotonic() < deadline:
            assert child.poll() is None, child.stderr.read().decode()[-2000:]
            time.sleep(0.02)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL and not (out / "results.json").exists()
    kept = {p.name: p.read_bytes() for p in cells.glob("*.json")}
    assert 3 <= len(kept) < 12 and all(json.loads(b) for b in kept.values())  # all whole
    (cells / ".torn.json.x.part").write_text('{"cell": ')  # what a kill mid-write leaves
    assert main(_bench_args(out)) == 0
    assert all((cells / n).read_bytes() == b for n, b in kept.items())  # reused, not rerun
    assert main(_bench_args(tmp_path / "whole")) == 0
    assert _outputs(out) == _outputs(tmp_path / "whole")


def test_a_full_disk_during_a_checkpoint_write_names_it_and_leaves_nothing(tmp_path,
                                                                           standin_path):
    target = tmp_path / "checkpoints" / "ckpt_64_steps.zip"
    target.parent.mkdir()
    res = _limited(fault_tasks.SAVE_CHECKPOINT, 16, str(target))
    assert res.returncode == 3, res.stderr[-2000:]
    assert res.stderr.strip().splitlines()[-1] == (
        f"[Errno 27] cannot write {target}: File too large")
    assert list(target.parent.iterdir()) == []  # neither the file nor its temp
    res = _limited(fault_tasks.SAVE_CHECKPOINT, 1 << 20, str(target))  # space freed
    assert res.returncode == 0, res.stderr[-2000:]
    with zipfile.ZipFile(target) as zf:
        assert zf.testzip() is None and "policy.pth" in zf.namelist()


def test_a_full_disk_during_a_cache_build_names_it_and_leaves_nothing(tmp_path):
    cache = tmp_path / "cache"
    res = _limited(fault_tasks.BUILD_CACHE, 8, str(ENVS_TESTS),
                   CROWDNAV_MIF_CACHE=str(cache))
    assert res.returncode == 3, res.stderr[-2000:]
    path = Path(res.stdout.split()[0])
    last = res.stderr.strip().splitlines()[-1]  # numpy reports a short write, no errno
    assert f"cannot write forecast cache {path}: " in last, last
    assert [p.name for p in path.parent.iterdir() if not p.name.endswith(".lock")] == []
    res = _limited(fault_tasks.BUILD_CACHE, 1 << 20, str(ENVS_TESTS),
                   CROWDNAV_MIF_CACHE=str(cache))
    assert res.returncode == 0, res.stderr[-2000:]
    from crowdnav_mif.envs.cache_store import verify

    assert verify(path)[0] is not None


def test_a_full_disk_during_a_results_write_names_it_then_a_rerun_completes(tmp_path,
                                                                            standin_path):
    out = tmp_path / "b"
    script = "import sys; from crowdnav_mif.cli import main; sys.exit(main(sys.argv[1:]))"
    res = _limited(script, 2, *_bench_args(out))
    assert res.returncode == 1, res.stderr[-2000:]
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"crowdnav-mif benchmark: error: [Errno 27] cannot write {out}/"), last
    assert last.endswith(": File too large")
    leftovers = [p for p in out.rglob("*") if p.is_file() and p.suffix != ".lock"]
    assert all(json.loads(p.read_text()) for p in leftovers if p.suffix == ".json")
    assert not [p for p in leftovers if p.name.endswith(".part")]
    assert main(_bench_args(out)) == 0  # space freed: the rerun completes
    assert main(_bench_args(tmp_path / "whole")) == 0
    assert _outputs(out) == _outputs(tmp_path / "whole")


@pytest.mark.slow
def test_a_lost_ray_node_loses_only_its_cells(tmp_path, standin_path):
    """Two 1-CPU Ray nodes and a task-free head on this machine
    (``ray.cluster_utils.Cluster``); node B's worker is SIGKILLed and B removed while it
    runs a cell. The lost cells are reported, the finished ones kept, and a rerun on the
    remaining node completes the grid with the records of an undisturbed local run."""
    pytest.importorskip("ray")
    res = subprocess.run([sys.executable, "-c", fault_tasks.RAY_NODE_LOSS, str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["lost"] >= 1 and doc["kept"] + doc["lost"] == doc["cells"], doc
    assert "tasks failed; the other" in doc["error"], doc
    assert doc["rerun_reused_kept"] and doc["records_equal_undisturbed"], doc
