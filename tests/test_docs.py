"""The documents point at files that exist, and the project stands alone.

A user gets the repository and nothing beside it: the README, docs/DESIGN.md and
docs/INTERFACES.md must not send readers to missing files, and no source, plan or
document may refer to the data folder that sat beside the repository while it was
built (the real scans now live in plans/data/partial_point_cloud/).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from .conftest import CLOUDS, REPO

DOCS = [REPO / "README.md", REPO / "docs" / "DESIGN.md", REPO / "docs" / "INTERFACES.md"]

#: Top-level folders whose paths, written in backticks (`plans/foo.yaml`), must exist.
REPO_DIRS = ("plans", "tests", "tools", "robots", "regrasp_exec", "docs")
#: Folders that are not part of the project's own files.
SKIP_DIRS = {".venv", "out", ".git", "__pycache__", ".pytest_cache", ".ruff_cache",
             ".hypothesis", "build"}

_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_LINK = re.compile(r"!?\[[^\]\n]*\]\(([^()\s]+)(?:\s+\"[^\"]*\")?\)")
_REPO_PATH = re.compile(r"^(?:{})/[\w./*-]*$".format("|".join(REPO_DIRS)))
# A path into the folder beside the repository (a relative path up and into it, or the
# same built in Python from REPO.parent). Assembled from pieces so that this file does
# not match itself.
_SIBLING = "sha" + "red"
_INTO_SIBLING = re.compile(
    r"\.\./(?:\.\./)*%s(?![\w-])|\.parent\s*/\s*[\"']%s[\"']|/work/%s\b" % ((_SIBLING,) * 3)
)


def _prose(text: str) -> str:
    """The Markdown without its fenced code blocks (their brackets are not links)."""
    return _FENCE.sub("", text)


def relative_links(text: str) -> list[str]:
    """Targets of the Markdown links ``[text](target)`` that are relative file paths.

    Web addresses, ``mailto:`` and in-page anchors are left out; ``#fragment`` is cut.
    Links inside code (fenced blocks, backtick spans) are not links.
    """
    prose = _CODE_SPAN.sub("", _prose(text))
    out = []
    for target in _LINK.findall(prose):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        target = target.split("#", 1)[0]
        if target:
            out.append(target)
    return out


def repo_paths(text: str) -> list[str]:
    """Repository paths written in backticks in the prose (``plans/cheezit_pivot3.yaml``).

    Only paths under :data:`REPO_DIRS`; placeholders (``robots/<name>.yaml``) are not paths.
    """
    return [s for s in _CODE_SPAN.findall(_prose(text)) if _REPO_PATH.match(s)]


def _exists(base: Path, target: str) -> bool:
    if any(ch in target for ch in "*?["):
        return any(base.glob(target))
    return (base / target).exists()


def project_files(root: Path = REPO, suffixes=(".py", ".yaml", ".yml", ".md")) -> list[Path]:
    """The project's own source, plan and document files (no venv, outputs or git data)."""
    found = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info")]
        found += [Path(folder) / f for f in files if f.endswith(suffixes)]
    return sorted(found)


# ----------------------------------------------------------------------------- links


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_relative_links_point_to_existing_files(doc):
    links = relative_links(doc.read_text(encoding="utf-8"))
    missing = [t for t in links if not _exists(doc.parent, t)]
    assert not missing, f"{doc.relative_to(REPO)}: links to missing files: {missing}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_backticked_repo_paths_exist(doc):
    paths = repo_paths(doc.read_text(encoding="utf-8"))
    missing = [p for p in paths if not _exists(REPO, p)]
    assert not missing, f"{doc.relative_to(REPO)}: paths that do not exist: {missing}"


def test_readme_links_the_design_and_the_interfaces():
    links = relative_links((REPO / "README.md").read_text(encoding="utf-8"))
    assert "docs/DESIGN.md" in links and "docs/INTERFACES.md" in links
    assert "DESIGN.md" in relative_links((REPO / "docs" / "INTERFACES.md").read_text())


def test_the_link_checks_can_fail(tmp_path):
    """The extractors find links and paths, and a missing target is noticed."""
    text = (
        "See [the design](docs/DESIGN.md#plan), [gone](no/such/file.md), [web](https://x.org),\n"
        "[anchor](#top) and `plans/cheezit_pivot3.yaml`, `plans/nothing.yaml`, `robots/<name>.yaml`.\n"
        "```yaml\nnot: [a link](nowhere.md)\n```\n"
    )
    assert relative_links(text) == ["docs/DESIGN.md", "no/such/file.md"]
    assert repo_paths(text) == ["plans/cheezit_pivot3.yaml", "plans/nothing.yaml"]
    assert [_exists(REPO, t) for t in relative_links(text)] == [True, False]
    assert [_exists(REPO, p) for p in repo_paths(text)] == [True, False]
    assert _exists(REPO, "tests/plans/real_*.yaml") and not _exists(REPO, "tests/plans/nope_*.yaml")


# ----------------------------------------------------------------------------- standing alone


def test_no_file_refers_to_the_folder_beside_the_repository():
    files = project_files()
    assert REPO / "README.md" in files and REPO / "tests" / "conftest.py" in files
    hits = []
    for f in files:
        for n, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if _INTO_SIBLING.search(line):
                hits.append(f"{f.relative_to(REPO)}:{n}: {line.strip()}")
    assert not hits, "paths outside the repository:\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "line, bad",
    [
        ("  cloud: ../../../" + _SIBLING + "/data/partial_point_cloud/x.ply", True),
        ("see `../" + _SIBLING + "/DESIGN.md` section 3", True),
        ("SHARED = REPO.parent / '" + _SIBLING + "'", True),
        ("  cloud: ../../plans/data/partial_point_cloud/x.ply", False),
        ("Hypothesis strategies " + _SIBLING + " by the tests", False),
        ("../" + _SIBLING + "_memory is another word", False),
    ],
)
def test_the_sibling_check_can_fail(line, bad):
    assert bool(_INTO_SIBLING.search(line)) == bad


def test_real_scans_ship_with_their_license_and_credit():
    names = {p.name for p in CLOUDS.iterdir()}
    assert {"cheezit_cracker_box.ply", "domino_sugar_box.ply", "LICENSE", "README.md"} <= names
    assert CLOUDS.is_relative_to(REPO)
    license_text = (CLOUDS / "LICENSE").read_text()
    assert license_text.startswith("MIT License")
    assert "Interacting Robotic Systems Laboratory" in license_text
    readme = (CLOUDS / "README.md").read_text()
    assert "irsl-sbu/Task-Oriented-Grasping-from-Point-Cloud-Representation" in readme
    assert "[LICENSE](LICENSE)" in readme
    for plan in sorted((REPO / "tests" / "plans").glob("real_*.yaml")):
        cloud = re.search(r"^\s*cloud:\s*(\S+)", plan.read_text(), re.M).group(1)
        assert (plan.parent / cloud).resolve().parent == CLOUDS.resolve(), plan.name
