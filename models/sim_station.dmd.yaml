# The simulated drake_phri station: the PR2 base at the world origin (world = robot
# base frame: X forward toward the human, Z up, Y to the robot's left), the left arm
# on its torso, and the plank (with the ball on its joints) welded by its robot grip
# to the gripper's tool frame.
#
# make_sim_station reads this file and adds scenario.arm.torso_lift (m) to the z of
# the torso weld below, and uses a plank/ball SDF written from the scenario's plank and
# ball configs when they differ from the defaults in plank_and_ball.sdf.
directives:
- add_model:
    name: pr2_base
    file: package://drake_phri/pr2_base.sdf
- add_weld:
    parent: world
    child: pr2_base::base_link
- add_model:
    name: pr2_left_arm
    file: package://drake_phri/pr2_left_arm.urdf
- add_weld:
    parent: pr2_base::base_link
    child: pr2_left_arm::torso_lift_link
    X_PC:
      translation: [-0.05, 0.0, 0.739675]
- add_model:
    name: plank
    file: package://drake_phri/plank_and_ball.sdf
- add_weld:
    parent: pr2_left_arm::l_gripper_tool_frame
    child: plank::robot_grip
