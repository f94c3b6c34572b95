"""Keys of cached results (reproduce's trial logs, the seed sweep's jobs): a hash of
everything the results depend on, the package's code included, so that a cache is reused
only by the code and the inputs that made it."""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's .py files and the model files beside it."""
    import drake_phri

    pkg = Path(drake_phri.__file__).resolve().parent
    files = sorted(pkg.rglob("*.py"))
    models = pkg.parent / "models"
    if models.is_dir():
        files += sorted(f for f in models.rglob("*") if f.is_file())
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(pkg.parent)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def content_key(fields: Mapping[str, Any]) -> str:
    """SHA-256 of `fields` (JSON, keys sorted; other values as str) and the code."""
    body = {**fields, "code": code_fingerprint()}
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()
