"""Provenance of a data set's labels: the package version and the git commit (and
whether the tree had local changes) of the code that made them, and the UTC time
stamps of the records (``now``)."""
from __future__ import annotations

import datetime as _dt
import subprocess
from pathlib import Path

from highfid.version import package_version


def now() -> str:
    """The UTC time to the second, ISO 8601 (``2026-12-24T01:40:00+00:00``): the time
    stamps of manifests, batch records and lock holders."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def git_commit() -> dict:
    """Commit of the source tree and whether it has local changes (None outside git)."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=10,
                               check=True).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        return {"git_commit": None, "git_dirty": None}
    return {"git_commit": sha, "git_dirty": dirty}


def provenance() -> dict:
    return {"package_version": package_version(), **git_commit()}
