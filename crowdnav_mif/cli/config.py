"""``crowdnav-mif config show | schema``: the resolved config of a setup, the JSON schema.

Thin layer over :mod:`agents.config`, :mod:`agents.schema` and :mod:`envs.schema`; heavy
imports happen inside the handlers so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

#: ``config schema --section`` names -> (module, model class)
SECTIONS: dict[str, tuple[str, str]] = {
    "env": ("crowdnav_mif.envs.schema", "EnvConfig"),
    "agent": ("crowdnav_mif.agents.schema", "AgentConfig"),
}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``config`` command with its ``show`` and ``schema`` subcommands."""
    p = sub.add_parser("config", help="show a setup's resolved config or the config schema",
                       description="The typed config schema (envs.schema, agents.schema): "
                       "one default, unit and range per key.")
    cmds = p.add_subparsers(dest="config_command", metavar="SUBCOMMAND", required=True)
    show = cmds.add_parser(
        "show", help="print the resolved config of a setup",
        description="The agent setup SETUP (a shipped config name such as ppo_mif_wlstm, or "
        "a YAML/TOML file) resolved through the schema: defaults <- file (with bases) <- "
        "--set overrides, with its env config resolved in full (every env key). Without "
        "SETUP: the defaults.")
    show.add_argument("setup", metavar="SETUP", nargs="?", default=None,
                      help="shipped config name or config file (default: the defaults)")
    show.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE",
                      help="dotted override, e.g. --set env.density=3 (repeatable)")
    show.add_argument("--json", action="store_true", help="print JSON instead of YAML")
    show.set_defaults(func=_show)
    schema = cmds.add_parser(
        "schema", help="print the JSON schema of the configs",
        description="The JSON schema of the env config (gym.make(..., config={...})) and "
        "of the agent setup config, as one JSON document {\"env\": ..., \"agent\": ...}.")
    schema.add_argument("--section", choices=sorted(SECTIONS), default=None,
                        help="print only this section's schema")
    schema.add_argument("--markdown", action="store_true",
                        help="print the env key table of docs/env.md instead")
    schema.add_argument("--write-docs", type=Path, default=None, metavar="FILE",
                        help="regenerate the env key table inside FILE (docs/env.md) in place")
    schema.set_defaults(func=_schema)


def resolved_config(setup: str | None, assignments: list[str]) -> dict[str, Any]:
    """The agent config of ``setup`` with ``env`` and ``eval_env`` resolved in full."""
    from crowdnav_mif.agents.config import eval_env_config, load_agent_config, validate_env_configs
    from crowdnav_mif.envs.episode import validate_config

    cfg = load_agent_config(setup, assignments=assignments)
    validate_env_configs(cfg)
    forum = str(cfg["env_id"]).startswith("CrowdNavForum")
    if forum:  # another env's keys are its own: shown as given
        cfg["eval_env"] = validate_config(eval_env_config(cfg))
        cfg["env"] = validate_config(cfg["env"])
    return cfg


def _show(args: argparse.Namespace) -> int:
    cfg = resolved_config(args.setup, args.assign)
    if args.json:
        print(json.dumps(cfg, indent=1))
    else:
        import yaml

        sys.stdout.write(yaml.safe_dump(cfg, sort_keys=False))
    return 0


def _schema(args: argparse.Namespace) -> int:
    import importlib

    if args.markdown or args.write_docs is not None:
        from crowdnav_mif.envs.schema import env_key_table, with_key_table

        if args.write_docs is None:
            sys.stdout.write(env_key_table())
            return 0
        from crowdnav_mif.io import atomic_write

        text = with_key_table(args.write_docs.read_text(encoding="utf-8"))
        with atomic_write(args.write_docs, "w") as f:
            f.write(text)
        return 0
    names = [args.section] if args.section else list(SECTIONS)
    doc = {}
    for name in names:
        module, cls = SECTIONS[name]
        doc[name] = getattr(importlib.import_module(module), cls).model_json_schema()
    print(json.dumps(doc[args.section] if args.section else doc, indent=1))
    return 0
