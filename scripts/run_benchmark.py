"""The real navigation benchmark: train PPO per observation setup, evaluate, ship policies.

    nice -n 5 .venv/bin/python scripts/run_benchmark.py \
        --setups none cv mif-wlstm oracle --densities 3 --eval-densities 3 1 --seeds 0 \
        --steps 200000 --episodes 500 --parallel 2 --out results/benchmark

The earlier name of ``crowdnav-mif benchmark --train ...`` (:func:`agents.grid.run_training_grid`):
the same flags, with ``--parallel N`` for ``--workers N``. Train every (setup, density,
seed), judge convergence, benchmark the models and the baselines on held-out pedestrians,
ship the best seed of each setup. Every phase resumes; ``--engine ray [--ray-address ADDR]``
runs the trainings and cells as Ray tasks (docs/agents.md).
"""

from __future__ import annotations

import sys

from crowdnav_mif.cli import main as cli_main


def translate(argv: list[str]) -> list[str]:
    """The ``crowdnav-mif`` argument list of a ``run_benchmark.py`` one."""
    out = ["benchmark", "--train"]
    for a in argv:
        if a == "--parallel":
            out.append("--workers")
        elif a.startswith("--parallel="):
            out.append("--workers=" + a.split("=", 1)[1])
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    return cli_main(translate(list(sys.argv[1:] if argv is None else argv)))


if __name__ == "__main__":
    sys.exit(main())
