"""The CLI's help matches the code: every command and flag is described, and the README's
commands use only flags that exist."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from crowdnav_mif.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command path, parser, its one-line help) for every command, depth first."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield (*path, name), sub, helps.get(name)
                yield from _parsers(sub, (*path, name))


def _subcommand(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(name)
    return None


COMMANDS = list(_parsers(build_parser()))


def test_there_are_commands_to_check() -> None:
    names = {" ".join(path) for path, _, _ in COMMANDS}
    assert {"benchmark", "cache info", "data download", "runs-status", "forecast-swap",
            "ship-weights"} <= names


@pytest.mark.parametrize("path,parser,summary", COMMANDS, ids=[" ".join(c[0]) for c in COMMANDS])
def test_every_command_has_a_description_and_every_flag_a_help(path, parser, summary) -> None:
    assert summary, f"crowdnav-mif {' '.join(path)}: no one-line help in its parent's list"
    assert parser.description, f"crowdnav-mif {' '.join(path)} --help: no description"
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) or action.help == argparse.SUPPRESS:
            continue
        name = action.option_strings or action.dest
        assert action.help, f"crowdnav-mif {' '.join(path)}: {name} has no help"
    text = parser.format_help()
    assert "%%" not in text, f"crowdnav-mif {' '.join(path)} --help prints '%%'"
    assert "``" not in text, f"crowdnav-mif {' '.join(path)} --help prints RST backticks"


def test_benchmark_train_help_is_the_training_grid(capsys) -> None:
    for argv in (["benchmark", "--help"], ["benchmark", "--train", "--help"]):
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 0
    plain, train = capsys.readouterr().out.split("usage: ")[1:]
    assert plain != train
    option = "--planners [PREDICTOR ...]"  # an evaluation-only flag: hidden with --train
    assert option in plain and option not in train
    assert "--seeds" in train and "The training grid" in train


def _readme_commands(text: str) -> list[list[str]]:
    """The token lists of every ``crowdnav-mif ...`` command in ``text``."""
    text = re.sub(r"\\\n\s*", " ", text)  # shell line continuations
    out = []
    for m in re.finditer(r"crowdnav-mif((?: +[^ `\n|#;)'\"]+)+)", text):
        out.append(m.group(1).split())
    return out


def _check_command(tokens: list[str]) -> str | None:
    """None if every flag of the command exists, else what is wrong."""
    parser, path = build_parser(), []
    for tok in tokens:
        sub = None if tok.startswith("-") else _subcommand(parser, tok)
        if sub is None:
            break
        parser, path = sub, [*path, tok]
    if not path and not all(t in ("--help", "-h", "--debug") for t in tokens):
        return f"crowdnav-mif {' '.join(tokens)}: no such command"
    known = {s for a in parser._actions for s in a.option_strings}
    for tok in tokens[len(path):]:
        flag = tok.split("=", 1)[0]
        if flag.startswith("--") and flag not in known:
            return f"crowdnav-mif {' '.join(path)}: no flag {flag}"
    return None


def test_readme_commands_use_existing_commands_and_flags() -> None:
    commands = _readme_commands((ROOT / "README.md").read_text(encoding="utf-8"))
    assert len(commands) >= 20
    problems = [p for p in map(_check_command, commands) if p]
    assert not problems, "\n".join(problems)


def test_the_check_finds_a_wrong_flag() -> None:
    assert _check_command(["cache", "build", "--workers", "2"]) is None
    assert _check_command(["cache", "build", "--no-such-flag"]) == (
        "crowdnav-mif cache build: no flag --no-such-flag")
    assert _check_command(["no-such-command"]).endswith("no such command")
    assert _readme_commands("`crowdnav-mif evaluate m.zip \\\n    --episodes 5`") == [
        ["evaluate", "m.zip", "--episodes", "5"]]


def test_evaluate_of_a_baseline_names_its_crowd(monkeypatch, capsys) -> None:
    monkeypatch.delenv("CROWDNAV_MIF_DATA", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", "/nonexistent-crowdnav-mif-test")
    assert main(["evaluate", "straight", "--episodes", "1"]) == 0
    assert "crowd: synthetic" in capsys.readouterr().out
