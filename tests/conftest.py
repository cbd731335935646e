"""Shared fixtures. Real-data tests use the data directory from $CROWDNAV_MIF_DATA.

Under CI (.ci/run sets CROWDNAV_MIF_REQUIRE_DATA=1) a missing data directory is a failure,
not a skip: real-data tests must run there.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The Edinburgh data directory; skips (or fails under CI) when absent."""
    env = os.environ.get("CROWDNAV_MIF_DATA")
    path = Path(env) if env else None
    if path is None or not any(path.glob("tracks.*.txt")):
        msg = f"no Edinburgh track files (CROWDNAV_MIF_DATA={env!r})"
        if os.environ.get("CROWDNAV_MIF_REQUIRE_DATA"):
            pytest.fail(msg + " but CROWDNAV_MIF_REQUIRE_DATA is set")
        pytest.skip(msg)
    return path


@pytest.fixture(scope="session")
def ray_session():
    """One local Ray for the session (2 CPUs, no dashboard), shut down at its end.

    Its workers inherit this environment, with the stand-in env (tests/agents) on
    PYTHONPATH. Skips without Ray, fails under CROWDNAV_MIF_REQUIRE_RAY (CI).
    """
    try:
        import ray
    except ImportError:
        if os.environ.get("CROWDNAV_MIF_REQUIRE_RAY"):
            pytest.fail("Ray is not installed but CROWDNAV_MIF_REQUIRE_RAY is set")
        pytest.skip("Ray is not installed (pip install 'crowdnav-mif[ray]')")
    agents_tests = str(Path(__file__).resolve().parent / "agents")
    mp = pytest.MonkeyPatch()
    mp.setenv("PYTHONPATH", os.pathsep.join(
        p for p in (agents_tests, os.environ.get("PYTHONPATH")) if p))
    before = signal.getsignal(signal.SIGTERM)
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    signal.signal(signal.SIGTERM, before)  # ray.init's handler would outlive other tests
    try:
        yield ray
    finally:
        ray.shutdown()
        mp.undo()


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch):
    """Each test session gets its own processed-data cache (never the user's)."""
    monkeypatch.setenv("CROWDNAV_MIF_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


_realdata_passed = 0


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Count real-data tests that passed (CI requires at least one)."""
    global _realdata_passed
    if report.when == "call" and report.passed and "realdata" in report.keywords:
        _realdata_passed += 1


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Under CROWDNAV_MIF_REQUIRE_DATA, a run in which no real-data test passed fails."""
    if os.environ.get("CROWDNAV_MIF_REQUIRE_DATA") and _realdata_passed == 0 and exitstatus == 0:
        print("\nCROWDNAV_MIF_REQUIRE_DATA is set but no real-data test passed", flush=True)
        session.exitstatus = 1
    elif os.environ.get("CROWDNAV_MIF_REQUIRE_DATA"):
        print(f"\nreal-data tests passed: {_realdata_passed}", flush=True)
