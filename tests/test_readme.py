"""The README's Python snippets run verbatim, each on its own (its imports included)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _snippets() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_readme_has_snippets() -> None:
    assert len(_snippets()) >= 2


def test_readme_snippets_run_verbatim(monkeypatch: pytest.MonkeyPatch) -> None:
    # the synthetic crowd: the snippets must work for a user without the data, too
    monkeypatch.delenv("CROWDNAV_MIF_DATA", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", "/nonexistent-crowdnav-mif-test")
    for i, code in enumerate(_snippets()):
        try:
            exec(compile(code, f"README.md snippet {i + 1}", "exec"), {})
        except Exception as exc:  # pragma: no cover - the message is the point
            pytest.fail(f"README.md snippet {i + 1} failed: {type(exc).__name__}: {exc}")
