# A stock PR2 through its own ROS 1 graph (docs/pr2.md), or `drake-phri emulate-pr2`
# standing in for it. run-hardware starts the ROS bridge, which joins the robot's
# master and speaks the LCM protocol to run-hardware on this machine's loopback
# (lcm.url keeps ttl=0: no multicast leaves the workstation).
name: hardware_pr2_ros
hardware: true
control_period: 0.25
command_limits:
  max_velocity: [0.1, 0.1, 0.2]
lcm:
  url: "udpm://239.241.129.92:20186?ttl=0"
transport: !Ros1Transport
  topic_map: diagrams/pr2_topics.yaml
  master_uri: ""    # "" = the environment's ROS_MASTER_URI (the PR2's, e.g. http://pr2c1:11311)
  ros_ip: ""        # "" = the environment's ROS_IP
safety:
  max_wrist_force: 60.0
# What the fake PR2 simulates (ignored by run-hardware): the equal partner holds the far
# end; the vision samples the ball at 4 Hz.
fixture:
  enabled: false
human:
  role: !EqualPartner {}
vision:
  period: 0.25
  noise_std: 0.01
goal_steps: [[0.0, 0.5]]
