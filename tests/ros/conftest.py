"""The ROS tests: a real rosmaster per test module (tests/ros/ros_rig.py)."""

from __future__ import annotations

import os

import pytest
from ros_rig import ROS_OK, RosMaster

if not ROS_OK:  # the set-up installs ROS (`make ros`); without it these tests cannot run
    if os.environ.get("CI"):  # CI must run them: a missing ROS is a failed set-up there
        raise RuntimeError("ROS 1 (rospy) is not installed: `make ros` failed")
    pytest.skip("ROS 1 (rospy) is not installed: run `make ros`", allow_module_level=True)


@pytest.fixture(scope="module")
def ros_master(tmp_path_factory):
    master = RosMaster(tmp_path_factory.mktemp("ros_home")).start()
    try:
        yield master
    finally:
        master.stop()
