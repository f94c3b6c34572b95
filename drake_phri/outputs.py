"""Output paths checked before a long run starts (not after it, when the results would be
lost): a folder where a file is asked for, or a folder that cannot be written, is an
error naming the option."""

from __future__ import annotations

import os
from pathlib import Path


def check_output_file(path: str | Path | None, option: str) -> None:
    """ValueError naming `option` unless `path` (None: nothing asked) can be written as a
    file: not an existing folder, its folder creatable and writable."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder, a file name is needed")
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"{option} {path}: cannot create its folder ({err.strerror})") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: its folder {parent} is not writable")
