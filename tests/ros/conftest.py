"""The ROS tests: a real rosmaster per test module (tests/ros/ros_rig.py)."""

from __future__ import annotations

import pytest
from ros_rig import ROS_OK, RosMaster

if not ROS_OK:  # the set-up installs ROS (Makefile); without it these tests cannot run
    pytest.skip("ROS 1 (rospy) is not installed: run `make test`", allow_module_level=True)


@pytest.fixture(scope="module")
def ros_master(tmp_path_factory):
    master = RosMaster(tmp_path_factory.mktemp("ros_home")).start()
    try:
        yield master
    finally:
        master.stop()
