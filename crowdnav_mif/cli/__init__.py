"""The ``crowdnav-mif`` command line: one CLI, each command a thin layer over the library.

Each command lives in its own module exposing ``register(subparsers)``; command modules keep
heavy imports (torch, envs, agents) inside their handlers so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from crowdnav_mif.cli.common import CLIError
from crowdnav_mif.cli.trust import trust_scope
from crowdnav_mif.engine import GridError

#: command modules, in --help order
COMMAND_MODULES: tuple[str, ...] = (
    "demo",  # make demo
    "data",  # data info / plot / download
    "train_predictor",  # train-wlstm / train-lstm / train-ilstm
    "eval_predictors",  # eval-predictors
    "fit_goal_stats",  # fit-goal-stats
    "render",  # render-episode
    "agents",  # train / evaluate / benchmark
    "compare",  # compare (paired statistics, why-it-loses)
    "cache",  # cache build / info / clear
    "runs",  # runs-status / forecast-swap / ship-weights
    "config",  # config show / schema
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = argparse.ArgumentParser(
        prog="crowdnav-mif",
        description="Robot crowd navigation in the Edinburgh Forum with MIF-WLSTM prediction.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"crowdnav_mif.cli.{name}")
        except ModuleNotFoundError as exc:  # a command module not written yet
            if exc.name != f"crowdnav_mif.cli.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with trust_scope(args):  # --trust-pickle holds for this command only
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one clear line unless --debug
        if args.debug:
            raise
        known = isinstance(exc, (CLIError, GridError, ValueError, FileNotFoundError, KeyError,
                                 OSError))
        msg = str(exc) if known else f"{type(exc).__name__}: {exc}"
        print(f"crowdnav-mif {args.command}: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
