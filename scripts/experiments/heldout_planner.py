r"""The MPC planner on a training run's held-out episodes: the line to read its curve against.

docs/agents.md, "Residual on the planner, and a slower fine-tuning". A run's EvalCallback
scores each checkpoint by the mean return on fixed train-split episodes (``train.eval_seed`` ...,
``train.n_eval_episodes``, the run's reward). This plays the same episodes with the MPC
planner that reads the run's forecast (the expert its BC cloned, the planner a residual
corrects) and prints its mean return and success, so a curve's "0.94" can be read against
what the planner does there. Usage::

    python scripts/experiments/heldout_planner.py runs/dense/ppo_bc_costs_mif_wlstm-d10-s0

The run folder's ``config.json`` (the resolved agent config) sets everything.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from crowdnav_mif.agents.config import eval_env_config
from crowdnav_mif.agents.planner import MPCPlanner
from crowdnav_mif.agents.rollout import make_env, run_episodes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path, help="a training run folder (with config.json)")
    args = ap.parse_args()
    path = args.run / "config.json"
    try:
        config = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SystemExit(f"{path}: {exc}") from None
    tr = config["train"]
    seeds = list(range(int(tr["eval_seed"]), int(tr["eval_seed"]) + int(tr["n_eval_episodes"])))
    env = make_env(config["env_id"], eval_env_config(config))
    planner = MPCPlanner(**dict((config.get("bc") or {}).get("planner", {})))
    records = run_episodes(env, planner, seeds)  # reset(seed=s): the EvalCallback's episodes
    returns = [r.reward_sum for r in records]
    successes = [r.success for r in records]
    print(json.dumps({"run": str(args.run), "episodes": len(seeds),
                      "predictor": config["env"]["observation"]["predictor"],
                      "mean_return": round(float(np.mean(returns)), 3),
                      "success": round(float(np.mean(successes)), 3)}))


if __name__ == "__main__":
    main()
