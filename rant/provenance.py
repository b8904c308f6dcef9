"""Which RANT made a result: the package version and, in a git checkout, the commit.

Standard library only and nothing done at import, so every process may import it. The
commit is that of the checkout the ``rant`` package was imported from (``+dirty`` when
tracked files differ from it); ``None`` for an installed wheel or when git is absent.
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

GIT_TIMEOUT_S = 5.0  # s (wall): git answers in milliseconds; a hung one must not stop a run


@functools.cache
def version() -> str:
    """The installed distribution's version (``0+unknown`` when not installed)."""
    from importlib import metadata

    try:
        return metadata.version("rant")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def _git(root: Path, *args: str) -> subprocess.CompletedProcess[str] | None:
    try:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None


@functools.cache
def git_commit() -> str | None:
    """The commit of the checkout holding this ``rant`` package, or None if there is none."""
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():  # a directory in a clone, a file in a worktree
        return None
    top = _git(root, "rev-parse", "--show-toplevel", "HEAD")
    if top is None or top.returncode != 0:
        return None
    toplevel, commit = top.stdout.split()[:2]
    if Path(toplevel).resolve() != root:
        return None  # the package sits in some other repository (a venv inside a project)
    dirty = _git(root, "diff", "--quiet", "HEAD", "--")
    return commit + ("+dirty" if dirty is not None and dirty.returncode == 1 else "")


def describe() -> str:
    """``rant 0.1.0 (commit abc1234)`` for ``--version``."""
    commit = git_commit()
    return f"rant {version()}" + (f" (commit {commit[:12]}{'+dirty' * commit.endswith('+dirty')})"
                                  if commit else "")
