"""The PR2 message types Debian does not package, generated from their definitions.

A PR2 workstation with the PR2's packages imports them as they are; elsewhere
(Debian bookworm) genpy generates them once from msg_defs/ into a cache folder. Only
pr2_mechanism_msgs/ListControllers is needed: the start-up check that the Cartesian
controller runs, and the fake PR2's answer to it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

DEFS = Path(__file__).resolve().parent / "msg_defs"
PACKAGE = "pr2_mechanism_msgs"
SERVICES = ("ListControllers",)


def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    digest = hashlib.sha256()
    for name in SERVICES:
        digest.update((DEFS / PACKAGE / "srv" / f"{name}.srv").read_bytes())
    return Path(base) / "drake_phri" / "ros_msgs" / digest.hexdigest()[:16]


def _generate(root: Path) -> None:
    """genpy's service generator into root/pr2_mechanism_msgs/srv, atomically (a
    temporary folder renamed into place), so concurrent processes never see half."""
    import genpy.generator

    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".gen-", dir=root.parent))
    try:
        out = tmp / PACKAGE / "srv"
        files = [str(DEFS / PACKAGE / "srv" / f"{name}.srv") for name in SERVICES]
        code = genpy.generator.SrvGenerator().generate_messages(PACKAGE, files, str(out), {})
        if code:
            raise RuntimeError(f"genpy could not generate {PACKAGE} (exit {code})")
        (tmp / PACKAGE / "__init__.py").write_text("")
        (out / "__init__.py").write_text(
            "".join(f"from ._{name} import *\n" for name in SERVICES)
        )
        try:
            os.rename(tmp, root)
        except OSError:  # another process got there first
            if not (root / PACKAGE / "srv" / "__init__.py").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def list_controllers_type():
    """pr2_mechanism_msgs.srv.ListControllers: the robot's own, else generated."""
    try:
        from pr2_mechanism_msgs.srv import ListControllers

        return ListControllers
    except ImportError:
        pass
    root = _cache_root()
    if not (root / PACKAGE / "srv" / "__init__.py").is_file():
        _generate(root)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    sys.modules.pop(PACKAGE, None)
    from pr2_mechanism_msgs.srv import ListControllers

    return ListControllers
