"""The repository as a newcomer sees it: docs without run-log wording, paths that exist,
a results tree that is lean, described and agrees with .gitignore."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: what docs/ and the README hold: method and results, never the log of a run
RUN_LOG = re.compile(
    r"session [0-9]|session-[0-9]|this session|the session|(?:\bat|\() ?[0-2][0-9]:[0-5][0-9]"
    r"|/work/|[a-z0-9]/shared/|\bissue #?[0-9]+",
    re.I,
)
#: a path into the repository, as the docs write one
PATH = re.compile(r"(?<![\w/.-])((?:results|docs|scripts|agents|crowdnav_mif|envs)/[\w./-]*\w/?)")


def _docs() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
            *sorted((ROOT / "scripts").rglob("README.md")),
            *sorted((ROOT / "results").rglob("README.md"))]


def _tracked(*args: str) -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                         check=True).stdout
    return [line for line in out.split("\0" if "-z" in args else "\n") if line]


def test_docs_hold_no_run_log_wording() -> None:
    found = [f"{p.relative_to(ROOT)}:{i}: {m.group(0)!r}" for p in _docs()
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             for m in RUN_LOG.finditer(line)]
    assert not found, "run-log wording in the docs:\n" + "\n".join(found)


def test_the_run_log_pattern_catches_what_it_should() -> None:
    for bad in ("Run A (00:55, real day", "measured at 06:43", "session 3 runs",
                "did not fit this session", "CROWDNAV_MIF_DATA=/work/shared/data",
                "the figures of issue 15"):
        assert RUN_LOG.search(bad), bad
    for good in ("a 2-hour session of people", "issues of the reference code", "12:1 ratio"):
        assert not RUN_LOG.search(good), good


def _paths(text: str) -> list[str]:
    """Concrete repository paths in ``text``: no globs, braces or placeholders."""
    out = []
    for m in PATH.finditer(text):
        p = m.group(1).rstrip(".")
        after = text[m.end(1):m.end(1) + 2]
        if re.search(r"[*{}<>]|[A-Z]{3,}|_$|-$", p) or any(c in after for c in "*{<"):
            continue
        out.append(p)
    return out


def _ignored(path: str) -> bool:
    """Whether ``path`` is a local output git ignores (a cell cache, a run folder)."""
    if shutil.which("git") is None:
        return False
    return any(subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", "--no-index", p],
                              capture_output=True).returncode == 0
               for p in (path, path.rstrip("/") + "/"))


def test_paths_in_the_docs_exist() -> None:
    missing = [f"{doc.relative_to(ROOT)}: {p}" for doc in _docs()
               for p in _paths(doc.read_text(encoding="utf-8"))
               if not (ROOT / p).exists() and not (doc.parent / p).exists() and not _ignored(p)]
    assert not missing, "paths the docs name that do not exist:\n" + "\n".join(missing)


def test_every_figure_in_the_docs_exists() -> None:
    images = [(doc, m.group(1)) for doc in _docs()
              for m in re.finditer(r"!\[[^\]]*\]\(([^)\s]+)\)", doc.read_text(encoding="utf-8"))]
    assert len(images) >= 3
    missing = [f"{doc.relative_to(ROOT)}: {img}" for doc, img in images
               if not (doc.parent / img).is_file()]
    assert not missing, "\n".join(missing)


def test_the_path_finder_skips_placeholders() -> None:
    text = ("`results/benchmark/nav/`, results/training/ppo_*-d3/best, "
            "`results/ablation/ppo_cv_x_VARIANT-d3-sSEED/`, results/training/ppo_., "
            "results/mif/wlstm_tau10.*")
    assert _paths(text) == ["results/benchmark/nav/"]


def test_tracked_files_are_not_ignored() -> None:
    ignored = _tracked("ls-files", "-ci", "--exclude-standard")
    assert not ignored, ".gitignore ignores tracked files:\n" + "\n".join(ignored[:20])


def test_results_are_lean_and_every_folder_has_a_readme() -> None:
    files = _tracked("ls-files", "-z", "results")
    size = sum((ROOT / f).stat().st_size for f in files if (ROOT / f).is_file())
    assert size <= 25 * 2**20, f"tracked results/ is {size / 2**20:.1f} MiB (target <= 25)"
    assert not [f for f in files if f.endswith("episodes.csv")], "store episodes.csv.gz"
    folders = {Path(f).parts[1] for f in files if len(Path(f).parts) > 2}
    assert {"benchmark", "mif", "training"} <= folders
    for folder in sorted(folders):
        readme = ROOT / "results" / folder / "README.md"
        assert readme.is_file(), f"results/{folder}/ has no README.md"
        text = readme.read_text(encoding="utf-8")
        assert "commit" in text and "`" in text, f"{readme}: no command or commit"
    layout = (ROOT / "README.md").read_text(encoding="utf-8").split("## Layout", 1)[1]
    for folder in sorted(folders):
        assert f"{folder}/" in layout, f"the README's layout does not list results/{folder}/"


def test_the_only_tracked_models_under_results_are_the_shipped_ones() -> None:
    zips = [f for f in _tracked("ls-files", "-z", "results") if f.endswith(".zip")]
    shipped = {p.read_bytes() for p in (ROOT / "agents" / "policies").glob("*.zip")}
    others = [z for z in zips if (ROOT / z).read_bytes() not in shipped]
    assert not others, f"model zips under results/ that do not ship: {others}"
    assert not [f for f in _tracked("ls-files", "results") if "/checkpoints/" in f]


def test_the_layout_lists_every_top_level_folder() -> None:
    layout = (ROOT / "README.md").read_text(encoding="utf-8").split("## Layout", 1)[1]
    tops = {Path(f).parts[0] for f in _tracked("ls-files") if len(Path(f).parts) > 1}
    missing = [t for t in sorted(tops) if not t.startswith(".") and f"\n{t}/" not in layout]
    assert not missing, f"the README's layout does not list: {missing}"
