"""The ROS tests: one real rosmaster for the session (tests/ros/ros_rig.py), and one
rospy node in the test process on it (rospy allows one node per process)."""

from __future__ import annotations

import os

import pytest
from ros_rig import ROS_OK, RosMaster

if not ROS_OK:  # the set-up installs ROS (`make ros`); without it these tests cannot run
    if os.environ.get("CI"):  # CI must run them: a missing ROS is a failed set-up there
        raise RuntimeError("ROS 1 (rospy) is not installed: `make ros` failed")
    pytest.skip("ROS 1 (rospy) is not installed: run `make ros`", allow_module_level=True)


@pytest.fixture(scope="session")
def ros_master(tmp_path_factory):
    master = RosMaster(tmp_path_factory.mktemp("ros_home")).start()
    try:
        yield master
    finally:
        master.stop()


@pytest.fixture(scope="session")
def ros_node(ros_master):
    """rospy initialised in this process as an anonymous node on the session's master."""
    import rospy

    os.environ["ROS_MASTER_URI"] = ros_master.uri
    os.environ["ROS_IP"] = "127.0.0.1"
    rospy.init_node("drake_phri_test", anonymous=True, disable_signals=True)
    yield rospy
