"""The ROS 1 side of the hardware boundary, for a stock PR2 (docs/pr2.md).

Everything here imports no Drake and none of drake_phri outside this package, and runs
under Python 3.8 (ROS Noetic) as well as 3.10+: rospy, the ROS message packages, numpy,
PyYAML and lcm only. The bridge (bridge.py) joins the robot's ROS master and speaks the
LCM protocol of docs/hardware_protocol.md to `drake-phri run-hardware` on the
workstation's loopback.
"""
