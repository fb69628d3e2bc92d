"""Whether a job can write where it is told to, checked before any compute."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["writable_problem"]


def writable_problem(path: str | Path) -> str | None:
    """Why ``path`` cannot be made or written as a folder (``None``: it can): it, or a
    folder above it, is a file, or its nearest existing folder is not writable."""
    path = Path(path).absolute()
    for parent in (path, *path.parents):
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is a file, not a folder"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"{parent} is not writable"
            return None
    return None
