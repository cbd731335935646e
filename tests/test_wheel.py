"""The built wheel installs one import name, crowdnav_mif; a user's own envs/ changes nothing.

The folders envs/ and agents/ install as crowdnav_mif.envs and crowdnav_mif.agents
(pyproject's package-dir). The test builds the wheel from a copy of the package sources (so
the checkout gets no build/ folder), installs it with ``pip --target`` and steps the env in a
fresh interpreter whose working directory, and the front of whose PYTHONPATH, hold decoy
``envs`` and ``agents`` packages, as a user's RL repository would.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: what the wheel is built from: the package folders and what pyproject.toml reads
SOURCES = ("pyproject.toml", "README.md", "crowdnav_mif", "envs", "agents")
#: source folder -> its installed package
INSTALLED_AS = {"crowdnav_mif": "crowdnav_mif", "envs": "crowdnav_mif/envs",
                "agents": "crowdnav_mif/agents"}
DECOY = "raise ImportError('the decoy {name} package was imported')\n"
FAST = {"synthetic": {"duration_s": 120.0}, "days": ["06Sep"]}

PROBE = """
import json, sys
import gymnasium as gym
import numpy as np
import crowdnav_mif
import crowdnav_mif.agents.config
env = gym.make("CrowdNavForum-v0", config=json.loads(sys.argv[1]))
obs, _ = env.reset(seed=0)
step = env.step(np.zeros(2, dtype=np.float32))
env.close()
mods = sys.modules
print(json.dumps({
    "files": {m: mods[m].__file__ for m in ("crowdnav_mif", "crowdnav_mif.envs.crowdnav_env",
                                              "crowdnav_mif.agents.config")},
    "entry_point": gym.spec("CrowdNavForum-v0").entry_point,
    "generic": sorted(m for m in mods if m.partition(".")[0] in ("envs", "agents")),
    "obs_keys": sorted(obs), "reward": float(step[1]),
}))
"""


def _pip(*args: str, cwd: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "pip", *args, "-q", "--disable-pip-version-check"],
                          cwd=cwd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"pip {args[0]} failed:\n{proc.stdout}\n{proc.stderr}"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src, out = tmp_path_factory.mktemp("src"), tmp_path_factory.mktemp("wheel")
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=skip)
        else:
            shutil.copy2(path, src / name)
    _pip("wheel", ".", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(out), cwd=src)
    (whl,) = out.glob("crowdnav_mif-*.whl")
    return whl


def test_wheel_installs_only_crowdnav_mif_with_every_package(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        (top_level,) = [n for n in names if n.endswith(".dist-info/top_level.txt")]
        assert zf.read(top_level).decode().split() == ["crowdnav_mif"]
    assert {n.split("/")[0] for n in names if ".dist-info/" not in n} == {"crowdnav_mif"}
    for folder, installed in INSTALLED_AS.items():  # every (sub)package and its data files
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.relative_to(ROOT / folder).as_posix()
            assert f"{installed}/{rel}" in names, f"{folder}/{rel} is not in the wheel"
    for data in ("crowdnav_mif/py.typed", "crowdnav_mif/envs/py.typed",
                 "crowdnav_mif/agents/py.typed", "crowdnav_mif/weights/wlstm_0.pt",
                 "crowdnav_mif/agents/policies/ppo_mif_wlstm-d3.zip",
                 "crowdnav_mif/agents/configs/ppo_mif_wlstm.yaml"):
        assert data in names, f"{data} is not in the wheel"


def test_installed_wheel_ignores_decoy_envs_and_agents(wheel, tmp_path):
    site, work = tmp_path / "site", tmp_path / "work"
    _pip("install", "--no-deps", "--no-index", "--target", str(site), str(wheel), cwd=tmp_path)
    for name in ("envs", "agents"):
        (work / name).mkdir(parents=True)
        (work / name / "__init__.py").write_text(DECOY.format(name=name))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(work), str(site)])}
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(FAST)], cwd=work, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    for module, file in got["files"].items():
        assert Path(file).resolve().is_relative_to(site.resolve()), f"{module} from {file}"
    assert got["entry_point"] == "crowdnav_mif.envs.crowdnav_env:CrowdNavForumEnv"
    assert got["generic"] == []
    assert got["obs_keys"] and math.isfinite(got["reward"])


def test_checkout_imports_its_own_envs_and_agents_without_an_install(tmp_path):
    # -S: no site processing, so no editable install's finder; the checkout and the venv's
    # libraries are all that is on the path, and the working directory is elsewhere
    libs = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sorted(libs)])}
    code = ("import json, crowdnav_mif.envs.crowdnav_env as e, crowdnav_mif.agents.rollout as r;"
            "print(json.dumps([e.__file__, r.__file__]))")
    proc = subprocess.run([sys.executable, "-S", "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    files = json.loads(proc.stdout.strip().splitlines()[-1])
    assert files == [str(ROOT / "envs" / "crowdnav_env.py"), str(ROOT / "agents" / "rollout.py")]
