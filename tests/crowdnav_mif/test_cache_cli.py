"""`crowdnav-mif cache build | info | clear` on a tiny day, through the real CLI entry point."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowdnav_mif.cli import main


def tiny_day(d: Path) -> Path:
    """12 pedestrians crossing the image over 10 min (test blocks: every 5th 120 s block)."""
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    body = []
    for k in range(12):
        f0 = 500 * k + int(rng.integers(0, 100))
        y = int(rng.integers(100, 400))
        pts = ";".join(f"[{60 + 5 * i} {y + i // 4} {f0 + i}]" for i in range(60))
        body.append(f"Properties.R{k + 1}=[60];\n TRACK.R{k + 1}=[{pts}];\n")
    (d / "tracks.03Mar.txt").write_text(
        "% Total number of trajectories in file are 12\n" + "".join(body))
    return d


@pytest.fixture()
def data(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("CROWDNAV_MIF_CACHE", str(tmp_path / "cache"))
    return tiny_day(tmp_path / "data")


def test_build_info_clear(data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["cache", "build", "--predictor", "cv", "--data", str(data), "--split", "test",
            "train", "--workers", "1", "--json"]
    assert main(args) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    rows = doc["caches"]
    assert [(r["day"], r["split"], r["built"]) for r in rows] == [
        ("03Mar", "test", True), ("03Mar", "train", True)]
    assert 0 < rows[0]["tracks"] < rows[1]["tracks"] and sum(r["tracks"] for r in rows) == 12
    assert doc["summary"]["built"] == 2 and doc["summary"]["spec"]["horizon"] == 40
    assert "build cv 03Mar test: " in cap.err and "forecast cache" in cap.err  # line + bar
    assert all(Path(r["path"], "meta.json").is_file() for r in rows)
    # an env of either split loads them as they are; a second run builds nothing
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    for split in ("test", "train"):
        env = CrowdNavForumEnv({"data": str(data), "split": split,
                                "observation": {"predictor": "cv"}})
        env.reset(seed=0)
        env.unwrapped.prebuild_forecast_cache()
    assert "building" not in capsys.readouterr().err
    assert main(args) == 0
    again = json.loads(capsys.readouterr().out)
    assert [r["built"] for r in again["caches"]] == [False, False]
    assert main(["cache", "info", "--verify", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["caches"]
    assert sorted((r["split"], r["status"]) for r in info) == [("test", "verified"),
                                                               ("train", "verified")]
    assert main(["cache", "clear", "--predictor", "cv", "--days", "03Mar"]) == 0
    assert "removed 4 entries" in capsys.readouterr().out  # 2 folders + 2 lock files
    assert main(["cache", "info", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["caches"] == []


def test_env_first_reset_announces_the_build(data: Path, capsys: pytest.CaptureFixture[str]):
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    env = CrowdNavForumEnv({"data": str(data), "split": "test",
                            "observation": {"predictor": "lm"}})
    env.reset(seed=0)
    err = capsys.readouterr().err
    assert "crowdnav-mif: building forecast cache lm 03Mar test (" in err
    assert "lm 03Mar: 100%" in err  # the tqdm bar


def test_errors(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cache", "build", "--data", str(data)]) == 1
    assert "name a predictor (--predictor mif-wlstm) or an agent setup" in capsys.readouterr().err
    assert main(["cache", "build", "--predictor", "cv", "--data", str(data),
                 "--days", "04Mar"]) == 1
    assert "no day '04Mar' in the data (found 03Mar)" in capsys.readouterr().err
    assert main(["cache", "build", "--predictor", "oracle", "--data", str(data)]) == 1
    assert "does not use the forecast cache" in capsys.readouterr().err
    assert main(["cache", "build", "--predictor", "cv", "--data", str(tmp_path / "none")]) == 1
    assert "no Edinburgh track files in" in capsys.readouterr().err
    assert main(["cache", "build", "--predictor", "cv", "--data", str(data),
                 "--predictor-config", "{bad"]) == 1
    assert "--predictor-config is not JSON" in capsys.readouterr().err


def test_build_as_ray_tasks(ray_session, data: Path, capsys: pytest.CaptureFixture[str]):
    args = ["cache", "build", "--predictor", "cv", "--data", str(data), "--split", "test",
            "train", "--engine", "ray", "--json"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"]["engine"] == "ray"
    assert [(r["split"], r["built"]) for r in doc["caches"]] == [("test", True), ("train", True)]
    assert all(Path(r["path"], "meta.json").is_file() for r in doc["caches"])  # the driver's
    assert main(["cache", "info", "--verify", "--json"]) == 0
    assert {r["status"] for r in json.loads(capsys.readouterr().out)["caches"]} == {"verified"}
    assert main(args) == 0  # built once: the second run finds them
    assert [r["built"] for r in json.loads(capsys.readouterr().out)["caches"]] == [False, False]


@pytest.mark.slow
def test_build_in_two_worker_processes(data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cache", "build", "--predictor", "cv", "--data", str(data), "--split", "test",
                 "train", "--workers", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["built"] for r in doc["caches"]] == [True, True]
    assert main(["cache", "info", "--verify", "--json"]) == 0
    assert {r["status"] for r in json.loads(capsys.readouterr().out)["caches"]} == {"verified"}


def test_mif_cache_holds_distinct_intentions_and_is_the_envs(data: Path, capsys):
    """The planned job asks the MIF for top_n intentions; the env then loads that cache."""
    from crowdnav_mif.envs.cache_jobs import plan_jobs
    from crowdnav_mif.envs.cache_store import verify
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    cfg = {"data": str(data), "split": "test", "observation": {"predictor": "mif-ilm"}}
    (job,) = plan_jobs(cfg, ["test"])
    assert job.predictor_config == {"nti": 3}
    env = CrowdNavForumEnv(cfg)
    assert env.forecaster.predictor.config["nti"] == 3
    assert main(["cache", "build", "--predictor", "mif-ilm", "--data", str(data), "--split",
                 "test", "--workers", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["caches"][0]["path"] == str(job.path)
    assert verify(job.path)[0] is not None
    cache = env.forecaster.day_cache(env.crowd_source.days[0], progress=False)
    label, prob = cache.frame(0, len(cache.ped)).label, cache.frame(0, len(cache.ped)).prob
    for lab, p in zip(label, prob, strict=True):
        used = lab[p > 0]
        assert len(set(used.tolist())) == len(used)
    assert ((prob > 0).sum(1) > 1).mean() > 0.5  # slots 2..3 filled, not padding
    assert "building" not in capsys.readouterr().err  # the env took the built cache
