"""Choose between predictor or planner configs by navigation on train-split pedestrians.

docs/agents.md, "Choosing the anchor by navigation". The planner (``mpc``) is run on the same
episodes of the train split of ``--days`` at ``--density`` with each config's forecasts, and
every row is paired against ``--reference`` (exact McNemar, paired bootstrap), as the
benchmark does. Forecast caches of the train split of those days are built on first use.

    CROWDNAV_MIF_DATA=... python scripts/experiments/nav_select_train.py --days 12Sep 06Sep \
        --density 10 --episodes 1000 --out nav_select --rows '{"mpc + lstm": ["lstm", {}],
        "mpc + mif-wlstm": ["mif-wlstm", {}], "mpc + mif-wlstm (anchor 50)": ["mif-wlstm",
        {"anchor_steps": 50}]}'
"""

from __future__ import annotations

import argparse
import json

from crowdnav_mif.agents.benchmark import (
    markdown_rows,
    planner_cell,
    pooled_rows,
    run_grid,
    split_cell,
    write_outputs,
)

from crowdnav_mif.io import markdown_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--days", nargs="+", default=None, help="default: every day")
    ap.add_argument("--density", type=int, default=10)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--chunk", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rows", required=True,
                    help="JSON: row label -> [predictor, config] or [predictor, config, "
                         "planner overrides]")
    ap.add_argument("--split", default="train", choices=("train", "test"),
                    help="test: only for an ablation of a choice already made")
    ap.add_argument("--reference", default=None, help="row label (default: the first)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    rows = json.loads(args.rows)
    cells = []
    for label, (name, cfg, *planner) in rows.items():
        obs = {"predictor_config": cfg} if cfg else {}
        env = {"split": args.split, "observation": obs}
        if args.days:
            env["days"] = list(args.days)
        c = planner_cell(name, args.density, args.episodes, env=env,
                         **(planner[0] if planner else {}))
        c["label"] = label
        cells += split_cell(c, args.chunk)
    cells.sort(key=lambda c: c["episodes"]["start"])
    results = run_grid(cells, args.workers, cache=f"{args.out}/cells")
    write_outputs(results, args.out, args.reference or next(iter(rows)))
    print(markdown_table(markdown_rows(pooled_rows(results))))


if __name__ == "__main__":
    main()
