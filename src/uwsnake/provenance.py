"""Where a result came from: package version, git revision and UTC time (for ``summary.json``)."""

from __future__ import annotations

import datetime as _dt
import functools
import subprocess
from pathlib import Path
from typing import Any

from . import __version__

__all__ = ["provenance", "git_revision"]


@functools.lru_cache(maxsize=1)
def git_revision() -> str | None:
    """The commit of the source tree the package was imported from (``-dirty`` with local
    changes), or None when it is not a git checkout or git is not installed."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=False)
        if rev.returncode != 0 or not rev.stdout.strip():
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return rev.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")


def provenance() -> dict[str, Any]:
    """``{"uwsnake_version", "git_revision", "created_utc"}`` (ISO 8601, seconds, ``Z``)."""
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
    return {"uwsnake_version": __version__, "git_revision": git_revision(),
            "created_utc": now.isoformat().replace("+00:00", "Z")}
