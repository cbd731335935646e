"""Module-level tasks and child scripts for the fault-injection tests (issue 25).

Spawned pool workers and Ray workers import this module by name (tests/agents is on their
``PYTHONPATH``), so its functions can be tasks.
"""

from __future__ import annotations

import os
import signal
import time


def square_or_die(item: tuple[str, int]) -> int:
    """``n * n`` after a short wait; ``("die", n)`` SIGKILLs its own worker process first."""
    what, n = item
    if what == "die":
        time.sleep(0.3)  # let the others start
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    return n * n


#: a child that writes a checkpoint of a tiny PPO (run under ``ulimit -f``)
SAVE_CHECKPOINT = """
import sys
import gymnasium as gym
from stable_baselines3 import PPO
from standin_env import STANDIN
from crowdnav_mif.agents.train import save_model_atomic
model = PPO("MultiInputPolicy", gym.make(STANDIN), n_steps=64, batch_size=64, seed=0,
            policy_kwargs={"net_arch": [64, 64]})
try:
    save_model_atomic(model, sys.argv[1], {"format": 1, "config": {}, "seed": 0})
except OSError as exc:
    print(exc, file=sys.stderr)
    sys.exit(3)
"""

#: a child that builds a forecast cache of a synthetic day (run under ``ulimit -f``)
BUILD_CACHE = """
import sys
sys.path.insert(0, sys.argv[1])
from conftest import make_tracks
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.envs.cache_store import cache_path, load_or_build
from crowdnav_mif.envs.crowd import DayReplay
from crowdnav_mif.envs.forecast_frame import ForecastSpec
day = DayReplay("T3", make_tracks(30, "T3", seed=5, duration=1200))
pred, spec = make_predictor("cv"), ForecastSpec()
print(cache_path(day, pred, spec))
try:
    load_or_build(day, pred, spec, progress=False)
except OSError as exc:
    print(exc, file=sys.stderr)
    sys.exit(3)
"""

#: a child that runs a benchmark grid on a 2-node Ray cluster and removes one node
#: mid-grid; prints one JSON line of what survived (tests/agents on PYTHONPATH)
RAY_NODE_LOSS = """
import json, sys, time
from pathlib import Path
import ray
from ray.cluster_utils import Cluster
import crowdnav_mif.agents.benchmark as bench
from crowdnav_mif.agents.benchmark import baseline_cell, cell_key, run_grid
from crowdnav_mif.engine import Engine, GridError
from standin_env import STANDIN

tmp = Path(sys.argv[1])
cells = [baseline_cell(b, 1, 40, STANDIN, seed_start=s) for b in ("orca", "straight")
         for s in (0, 40, 80)]
undisturbed = run_grid(cells, workers=1, progress=False)
# the head runs no task; nodes A and B one each, so B is always busy while cells remain
cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
first = cluster.add_node(num_cpus=1)
node = cluster.add_node(num_cpus=1)
ray.init(address=cluster.address, logging_level="error")
cluster.wait_for_nodes()


@ray.remote(num_cpus=1)
def warm():  # a started worker on each node (reused by the cells): B starts at once
    import os
    import gymnasium as gym
    import crowdnav_mif.agents.benchmark  # noqa: F401
    gym.make(STANDIN).close()
    return os.getpid()


from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy as On
_, worker_b = ray.get([warm.options(scheduling_strategy=On(n.node_id, soft=False)).remote()
                       for n in (first, node)])
store, removed = bench._store, []

def store_then_lose_a_node(cache, res):
    store(cache, res)
    if not removed:  # after the first finished cell, B inside a cell: its first or next
        import os, signal
        removed.append(1)
        time.sleep(0.1)  # B, if it finished first, has taken its next cell
        os.kill(worker_b, signal.SIGKILL)  # its worker, then the whole node
        cluster.remove_node(node, allow_graceful=False)

bench._store = store_then_lose_a_node
cache = tmp / "cells"
error = ""
try:
    run_grid(cells, progress=False, cache=cache, engine=Engine("ray"))
except GridError as exc:
    error = str(exc)
bench._store = store
kept = {p.name: p.read_bytes() for p in cache.glob("*.json") if p.name != "failed.json"}
lost = len(json.loads((cache / "failed.json").read_text())) if error else 0
done = run_grid(cells, progress=False, cache=cache, engine=Engine("ray"))
ray.shutdown()
cluster.shutdown()
reused = all((cache / n).read_bytes() == b for n, b in kept.items())
same = all(json.dumps(a["records"], sort_keys=True) == json.dumps(b["records"], sort_keys=True)
           for a, b in zip(done, undisturbed, strict=True))
print(json.dumps({"cells": len(cells), "kept": len(kept), "lost": lost, "error": error[:300],
                  "rerun_reused_kept": reused, "records_equal_undisturbed": same}))
"""
