# The stock PR2's ROS graph as the bridge uses it (drake_phri/hardware/ros/topic_map.py;
# docs/pr2.md, "Topics"). These are the defaults: a lab's own file lists only what it
# changes, e.g. its ball tracker's topic.
command:            # pr2_controller_configuration/pr2_jt_controllers.launch starts l_cart
  topic: /l_cart/command_pose
  type: geometry_msgs/PoseStamped
  frame: base_link
  rate: 50.0        # Hz
  max_lead: [0.04, 0.04, 0.1]   # m, m, rad ahead of the measured pose at most
pose:               # tf base_link -> l_gripper_tool_frame
  base_frame: base_link
  tool_frame: l_gripper_tool_frame
  rate: 100.0
wrench:             # ethercat_hardware wg06 with enable_ft_sensor; gravity not removed
  topic: /ft/l_gripper_motor
  type: geometry_msgs/WrenchStamped
  frame: l_force_torque_link
  sensor_offset: [-0.18, 0.0, 0.0]
  sign: 1.0
  rest_force: 11.0
  rest_tolerance: 8.0
  rest_time: 0.5
ball:               # the lab's tracker: the ball's centre in base_link at >= 4 Hz
  topic: /ball_tracker/point
  type: geometry_msgs/PointStamped
  frame: base_link
  timeout: 0.75
controller:
  name: l_cart
  list_service: /pr2_controller_manager/list_controllers
bag: ""
