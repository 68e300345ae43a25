"""Which code wrote a row: the package version, a hash of the harness and controllers sources,
and git's commit when the sources are a checkout.

A campaign records it in its manifest, in every part file and in every row (`code_version`); a
resume by other code is refused unless asked for (rows of two versions are two experiments).
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the directory holding harness/ and controllers/
PACKAGES = ("harness", "controllers")
DISTRIBUTION = "freeflyer-harness"


def source_hash(root: Path = ROOT) -> str:
    """12 hex digits of sha256 over every .py file of harness/ and controllers/ under `root`
    (relative path and content, in path order), and the shipped suites: an edit anywhere in
    the code that computes a row changes it."""
    digest = hashlib.sha256()
    files = sorted(p for package in PACKAGES for pattern in ("*.py", "*.toml")
                   for p in (root / package).rglob(pattern) if "__pycache__" not in p.parts)
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


def _git_commit(root: Path) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = done.stdout.strip()
    return commit[:12] if done.returncode == 0 and commit else None


def _package_version() -> str:
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"


def code_version(root: Path = ROOT) -> dict[str, str | None]:
    """{"package", "sources", "git"} of the code under `root` (default: this code)."""
    return {"package": _package_version(), "sources": source_hash(root),
            "git": _git_commit(root)}


# Hashed when the code is imported (a pool worker's fork server imports it once): the code
# this process runs, not what the files say later, after an edit.
_IMPORTED = {"package": _package_version(), "sources": source_hash()}


def current() -> dict[str, str | None]:
    """This process's package version and source hash, as imported (what a worker stamps on
    its rows; git is not asked: a worker may have no git)."""
    return dict(_IMPORTED)


@functools.cache
def current_with_git() -> dict[str, str | None]:
    """current() and git's commit, computed once (what a manifest records)."""
    return {**current(), "git": _git_commit(ROOT)}


def version_text(version: dict | None) -> str:
    """One short name of a version, as the code_version column stores it:
    `0.1.0+src3f28ea5cd09a` (the git commit is shown by describe, not compared)."""
    if not version:
        return "unknown (written before versions were recorded)"
    return f"{version.get('package')}+src{version.get('sources')}"


def describe(version: dict | None) -> str:
    """version_text with the git commit, for messages."""
    text = version_text(version)
    if version and version.get("git"):
        text += f" (git {version['git']})"
    return text
