"""Killable pools: SIGINT / SIGTERM end a benchmark and every one of its workers."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _children(pid: int) -> set[int]:
    """Living descendants of ``pid`` (from /proc)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z":
            kids.setdefault(int(fields[1]), []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_signal_ends_the_benchmark_and_all_its_workers(tmp_path, standin_path, sig):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), os.environ["PYTHONPATH"]])}
    cmd = [sys.executable, "-m", "crowdnav_mif", "benchmark", "--models", "--baselines",
           "straight", "orca", "stay", "--densities", "1", "--episodes", "1000000",
           "--workers", "2", "--env-id", standin_path, "--out", str(tmp_path / "out"),
           "--json"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 3:  # 2 workers + tracker
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            workers = _children(proc.pid)
            time.sleep(0.2)
        assert len(workers) >= 3, "the pool never started"
        time.sleep(1.0)  # the workers are starting or inside their cells
        workers = _children(proc.pid)
        proc.send_signal(sig)
        rc = proc.wait(timeout=20)  # generous: the test machine may be loaded
        t0 = time.monotonic()
        while any(_alive(w) for w in workers) and time.monotonic() - t0 < 5:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "orphaned pool workers"
        if sig == signal.SIGKILL:  # no cleanup in the parent: the kernel's parent-death signal
            assert rc == -signal.SIGKILL
            return
        assert rc == 130
        err = proc.stderr.read() if proc.stderr else ""
        assert "Traceback" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_a_ray_benchmark_and_the_ray_it_started(tmp_path, standin_path, sig):
    if importlib.util.find_spec("ray") is None:
        if os.environ.get("CROWDNAV_MIF_REQUIRE_RAY"):
            pytest.fail("Ray is not installed but CROWDNAV_MIF_REQUIRE_RAY is set")
        pytest.skip("Ray is not installed")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), os.environ["PYTHONPATH"]])}
    env.pop("RAY_ADDRESS", None)  # the command starts its own Ray, joins no other
    cmd = [sys.executable, "-m", "crowdnav_mif", "benchmark", "--models", "--baselines",
           "straight", "orca", "--densities", "1", "--episodes", "1000000", "--workers", "2",
           "--env-id", standin_path, "--out", str(tmp_path / "out"), "--json",
           "--engine", "ray"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 90
        tasks: list[int] = []
        while time.monotonic() < deadline and len(tasks) < 2:  # both cells running
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            tasks = [p for p in _children(proc.pid) if "ray::run_cell_task" in _cmdline(p)]
            time.sleep(0.2)
        assert len(tasks) == 2, "the Ray tasks never started"
        started = _children(proc.pid)  # gcs, raylet, agents, workers
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == 130
        t0 = time.monotonic()
        while any(_alive(p) for p in started) and time.monotonic() - t0 < 10:
            time.sleep(0.1)
        assert not [_cmdline(p) for p in started if _alive(p)], "Ray processes left behind"
        err = proc.stderr.read() if proc.stderr else ""
        assert "Traceback" not in err and "SIGTERM received" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _default_sigint() -> None:
    """In the child, before exec: SIGINT as from a terminal's Ctrl-C.

    A suite started as a background job (``cmd &`` in a script, ``nohup``) ignores SIGINT and
    its children inherit that, so the command under test would never see the signal.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""
