"""Makes rospy importable from a Python environment that does not ship it.

ROS 1's Python packages live outside a virtual environment: Debian's in
/usr/lib/python3/dist-packages, Noetic's in /opt/ros/noetic/lib/python3/dist-packages.
They are appended to sys.path (never prepended), so the environment's own numpy and
PyYAML stay first.
"""

from __future__ import annotations

import os
import sys
from typing import List

# Where ROS 1's Python packages are, in the order they are tried. The environment
# variable DRAKE_PHRI_ROS_PYTHONPATH (os.pathsep-separated) comes first.
ROS_PYTHON_DIRS = (
    "/opt/ros/noetic/lib/python3/dist-packages",
    "/usr/lib/python3/dist-packages",
)
INSTALL_HINT = (
    "rospy is not importable: on Debian bookworm `apt-get install ros-core python3-rospy "
    "python3-tf2-ros python3-rosbag python3-genpy python3-geometry-msgs`, on Noetic "
    "`source /opt/ros/noetic/setup.bash`"
)


class RosUnavailable(RuntimeError):
    """rospy (or a ROS message package) cannot be imported here."""


def ros_python_dirs() -> List[str]:
    """The folders appended to sys.path, those that exist."""
    extra = os.environ.get("DRAKE_PHRI_ROS_PYTHONPATH", "")
    dirs = [d for d in extra.split(os.pathsep) if d] + list(ROS_PYTHON_DIRS)
    return [d for d in dirs if os.path.isdir(d)]


def ensure_rospy() -> None:
    """Imports rospy, appending ROS's Python folders to sys.path first if needed;
    raises RosUnavailable with the install hint when it still cannot."""
    try:
        import rospy  # noqa: F401

        return
    except ImportError:
        pass
    for folder in ros_python_dirs():
        if folder not in sys.path:
            sys.path.append(folder)
    try:
        import rospy  # noqa: F401
    except ImportError as err:
        raise RosUnavailable(f"{INSTALL_HINT} ({err})") from None


def ros_available() -> bool:
    """True where ensure_rospy succeeds (for tests and the CLI's checks)."""
    try:
        ensure_rospy()
    except RosUnavailable:
        return False
    return True


def subprocess_env(base: dict | None = None) -> dict:
    """An environment whose Python finds ROS's packages after its own (PYTHONPATH
    appended): for the bridge and the fake PR2 started as subprocesses."""
    env = dict(os.environ if base is None else base)
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    for folder in ros_python_dirs():
        if folder not in parts:
            parts.append(folder)
    env["PYTHONPATH"] = os.pathsep.join(parts)
    return env
