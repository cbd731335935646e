"""PPO training throughput: env steps/s of `agents.train.train`, split into rollout and update.

    nice -n 5 .venv/bin/python scripts/bench/bench_train.py --config ppo_none --density 3 \
        --steps 16384 --layout subproc:2:512 dummy:16:128 --set features.type=attention

Each layout is ``VEC:N_ENVS:N_STEPS`` (vec env kind, envs, rollout length per env); every
variant trains the same number of env steps from scratch (no evaluation, no checkpoints) and
reports the median over ``--repeats`` of steps/s (over the whole ``train`` call, and inside
``learn`` only: short runs of setups with forecast caches or behaviour cloning spend seconds
before the first step), plus the share of wall time spent collecting rollouts (env steps +
policy forward) vs in PPO updates (forward/backward). Medians and ratios come from one run;
the machine is shared, so compare rows of one run only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from typing import Any

from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.train import train
from stable_baselines3.common.callbacks import BaseCallback


class PhaseTimer(BaseCallback):
    """Wall time inside rollouts and inside ``learn``.

    Rollouts: ``_on_rollout_start`` .. ``_on_rollout_end``; ``learn``: ``_on_training_start``
    .. ``_on_training_end``, without the setup before it (env construction, forecast-cache
    loading, behaviour cloning).
    """

    def __init__(self) -> None:
        super().__init__()
        self.rollout_s = 0.0
        self.learn_s = 0.0
        self._t0 = 0.0
        self._learn_t0 = 0.0

    def _on_training_start(self) -> None:
        self._learn_t0 = time.perf_counter()

    def _on_training_end(self) -> None:
        self.learn_s = time.perf_counter() - self._learn_t0

    def _on_rollout_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.rollout_s += time.perf_counter() - self._t0

    def _on_step(self) -> bool:
        return True


def run_variant(name: str, layout: str, args: argparse.Namespace, extra: list[str]) -> dict:
    """Train one layout ``--repeats`` times; the median steps/s and rollout share."""
    vec, n_envs, n_steps = layout.split(":")
    rows = []
    for rep in range(args.repeats):
        cfg = load_agent_config(name, assignments=[
            f"env.density={args.density}", f"train.total_timesteps={args.steps}",
            f"train.n_envs={n_envs}", f"train.vec_env={vec}", f"ppo.n_steps={n_steps}",
            "train.eval_freq=0", "train.checkpoint_freq=0", "train.progress_bar=false",
            "train.tensorboard=false", f"seed={rep}", *extra])
        timer = PhaseTimer()
        with tempfile.TemporaryDirectory() as out:
            res = train(cfg, out_dir=out, callback=timer, log=lambda m: None)
        rows.append({"steps_per_s": res.steps_per_s, "rollout_share": timer.rollout_s / res.wall_s,
                     "learn_steps_per_s": res.timesteps / timer.learn_s,
                     "setup_s": res.wall_s - timer.learn_s})
    return {
        "config": name, "layout": layout, "set": extra,
        "steps_per_s": statistics.median(r["steps_per_s"] for r in rows),
        "learn_steps_per_s": statistics.median(r["learn_steps_per_s"] for r in rows),
        "setup_s": statistics.median(r["setup_s"] for r in rows),
        "rollout_share": statistics.median(r["rollout_share"] for r in rows),
        "runs": rows,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", default="ppo_none")
    p.add_argument("--density", type=int, default=3)
    p.add_argument("--steps", type=int, default=16384)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--layout", nargs="+", default=["subproc:2:512", "dummy:16:128"])
    p.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    out: list[dict[str, Any]] = []
    for layout in args.layout:
        r = run_variant(args.config, layout, args, args.assign)
        out.append(r)
        if not args.json:
            print(f"{args.config:14s} {layout:16s} {' '.join(args.assign):40s} "
                  f"{r['steps_per_s']:8.0f} steps/s  ({r['learn_steps_per_s']:.0f} in learn, "
                  f"setup {r['setup_s']:.1f} s)  rollout {100 * r['rollout_share']:4.1f} %",
                  flush=True)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
