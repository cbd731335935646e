"""What every engine task carries (crowdnav_mif.engine.TaskContext) and the engine checks."""

from __future__ import annotations

import os

import pytest

from crowdnav_mif.engine import Engine, EngineError, TaskContext, TaskFailure, guarded


def _fail(item):
    raise ValueError(f"bad item {item}")


def test_a_worker_with_other_track_files_refuses_the_task(tmp_path, monkeypatch):
    data = tmp_path / "data"
    data.mkdir()
    (data / "tracks.03Mar.txt").write_text("one")
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(data))
    monkeypatch.setenv("CROWDNAV_MIF_CACHE", str(tmp_path / "cache"))
    ctx = TaskContext.capture()
    assert ctx.data_dir == str(data) and len(ctx.data_digest) == 64
    monkeypatch.delenv("CROWDNAV_MIF_DATA")
    monkeypatch.chdir(tmp_path / "data")
    ctx.apply()  # the driver's paths, in a worker
    assert os.environ["CROWDNAV_MIF_DATA"] == str(data) and os.getcwd() == ctx.cwd
    (data / "tracks.03Mar.txt").write_text("other")  # another copy on the worker
    with pytest.raises(EngineError, match=r"track files at .*data on \S+ differ from the "
                       r"driver's \(digest \w{12} vs \w{12}\)"):
        ctx.apply()
    out = guarded(len, ctx, "abc")
    assert isinstance(out, TaskFailure) and out.error.startswith("EngineError: track files")


def test_asked_for_data_travels_even_when_empty(tmp_path, monkeypatch):
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(tmp_path / "none"))
    ctx = TaskContext.capture()  # the worker then fails as the driver would: no fallback
    assert ctx.data_dir == str(tmp_path / "none") and ctx.data_digest == ""


def test_guarded_turns_an_error_into_a_failure(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ctx = TaskContext.capture()
    out = guarded(_fail, ctx, 7)
    assert isinstance(out, TaskFailure) and out.error == "ValueError: bad item 7"
    assert "Traceback" in out.traceback and out.host
    assert guarded(len, ctx, "abc") == 3
    gone = TaskContext(str(tmp_path / "gone"), None, "", None)
    assert "does not exist on" in guarded(len, gone, "abc").error


def test_engine_checks():
    with pytest.raises(EngineError, match=r"unknown engine 'spark' \(known: local, ray\)"):
        Engine("spark").check()
    with pytest.raises(EngineError, match="--ray-address needs --engine ray"):
        Engine("local", "auto").check()
