"""Where sequences live: --data DIR, else $SLAMEVAL_DATA, else a per-user cache directory."""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs


def data_root(data: Path | None = None) -> Path:
    """The KITTI-layout root to read sequences from (and to generate built-in sequences into)."""
    if data is not None:
        return Path(data)
    env = os.environ.get("SLAMEVAL_DATA")
    if env:
        return Path(env)
    return Path(platformdirs.user_cache_dir("slameval")) / "simtown"
