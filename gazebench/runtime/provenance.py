"""Which code produced a result: the git commit of the checkout gazebench runs from."""

from __future__ import annotations

import subprocess
from pathlib import Path

from gazebench.runtime.paths import SOURCE_ROOT


def git_commit(repo: str | Path | None = SOURCE_ROOT) -> str | None:
    """HEAD's commit hash, with `-dirty` when tracked files differ from it; None outside git.

    An installed wheel (no source checkout) has no commit of its own: None, rather than the
    commit of whatever repository the venv happens to sit in.
    """
    if repo is None:
        return None

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=20, check=True
        ).stdout.strip()

    try:
        head = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{head}-dirty" if dirty else head
