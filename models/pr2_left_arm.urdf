<?xml version="1.0"?>
<!--
  A PR2-like 7-DOF left arm, written for drake_phri from the published PR2 kinematics
  (../../shared/reference/PR2_AND_TASK_FACTS.md): joint names, axes, origins, position
  limits, damping, effort limits, link masses. Velocity limits are the nominal ones
  scaled by 0.6, as in the published description. Inertias are those of solid
  cylinders/boxes of the stated masses. Collision geometry is primitive (one cylinder or
  box a link); the visual geometry, also primitive, gives the links PR2-like shapes:
  the shoulder housing with its yoke, roll housings, clevises at the elbow and wrist,
  the F/T adapter and a gripper with two fingers holding the plank's edge.

  Root: torso_lift_link (the torso after its prismatic lift), welded by the scene
  directives at (-0.05, 0, 0.739675 + torso_lift) in the robot base frame.

  Wrist force/torque sensor: l_wrist_roll_link carries the 0.0356 m sensor adapter
  (radius 0.0225 m); the fixed joint l_force_torque_joint at its far face is the
  sensor weld, and everything distal (palm, tool, held plank) hangs from it.
  The sensor frame is the child frame of that joint (= l_gripper_palm_link frame).

  Upper arm roll and forearm roll links are merged with the links they carry.
  Self-collisions are filtered (the drake_phri station filters the arm, the plank and
  the ball against each other; the arm has no contacts in the task).
-->
<robot name="pr2_left_arm" xmlns:drake="http://drake.mit.edu">
  <material name="pr2_light"><color rgba="0.86 0.86 0.88 1"/></material>
  <material name="pr2_grey"><color rgba="0.6 0.6 0.62 1"/></material>
  <material name="pr2_dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="pr2_red"><color rgba="0.7 0.15 0.12 1"/></material>

  <link name="torso_lift_link">
    <inertial>
      <origin xyz="-0.1 0 -0.08" rpy="0 0 0"/>
      <mass value="36.449"/>
      <inertia ixx="1.85" ixy="0" ixz="0" iyy="1.03" iyz="0" izz="1.37"/>
    </inertial>
    <!-- Torso column -->
    <visual>
      <origin xyz="-0.1 0 -0.2" rpy="0 0 0"/>
      <geometry><box size="0.3 0.62 0.5"/></geometry>
      <material name="pr2_grey"/>
    </visual>
    <!-- Shoulder mounting plate -->
    <visual>
      <origin xyz="-0.1 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.26 0.5 0.02"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="-0.1 0 -0.2" rpy="0 0 0"/>
      <geometry><box size="0.3 0.62 0.5"/></geometry>
    </collision>
  </link>

  <joint name="l_shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="l_shoulder_pan_link"/>
    <origin xyz="0 0.188 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.715" upper="2.285" effort="30" velocity="2.088"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="l_shoulder_pan_link">
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="25.8"/>
      <inertia ixx="0.4085" ixy="0" ixz="0" iyy="0.4085" iyz="0" izz="0.129"/>
    </inertial>
    <!-- Shoulder housing (pan axis) -->
    <visual>
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.34"/></geometry>
      <material name="pr2_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
      <material name="pr2_light"/>
    </visual>
    <!-- Pan joint ring -->
    <visual>
      <origin xyz="0 0 -0.29" rpy="0 0 0"/>
      <geometry><cylinder radius="0.105" length="0.03"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <!-- Yoke plates carrying the lift axis -->
    <visual>
      <origin xyz="0.08 0.075 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.02 0.15"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <visual>
      <origin xyz="0.08 -0.075 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.02 0.15"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.4"/></geometry>
    </collision>
  </link>

  <joint name="l_shoulder_lift_joint" type="revolute">
    <parent link="l_shoulder_pan_link"/>
    <child link="l_shoulder_lift_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="l_shoulder_lift_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.75"/>
      <inertia ixx="0.010267" ixy="0" ixz="0" iyy="0.0088" iyz="0" izz="0.010267"/>
    </inertial>
    <!-- Lift joint hub (between the yoke plates) -->
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.07" length="0.13"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.08" length="0.16"/></geometry>
    </collision>
  </link>

  <joint name="l_upper_arm_roll_joint" type="revolute">
    <parent link="l_shoulder_lift_link"/>
    <child link="l_upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="3.9" effort="30" velocity="3.27"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_upper_arm_link">
    <inertial>
      <origin xyz="0.214 0 0" rpy="0 0 0"/>
      <mass value="6.12"/>
      <inertia ixx="0.011016" ixy="0" ixz="0" iyy="0.087108" iyz="0" izz="0.087108"/>
    </inertial>
    <!-- Upper arm roll housing -->
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.07" length="0.1"/></geometry>
      <material name="pr2_light"/>
    </visual>
    <!-- Upper arm -->
    <visual>
      <origin xyz="0.21 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.058" length="0.24"/></geometry>
      <material name="pr2_light"/>
    </visual>
    <visual>
      <origin xyz="0.21 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.2 0.06 0.02"/></geometry>
      <material name="pr2_grey"/>
    </visual>
    <!-- Elbow clevis -->
    <visual>
      <origin xyz="0.37 0.055 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.015 0.09"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <visual>
      <origin xyz="0.37 -0.055 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.015 0.09"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0.214 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
    </collision>
  </link>

  <joint name="l_elbow_flex_joint" type="revolute">
    <parent link="l_upper_arm_link"/>
    <child link="l_elbow_flex_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="l_elbow_flex_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.9"/>
      <inertia ixx="0.0037169" ixy="0" ixz="0" iyy="0.0028738" iyz="0" izz="0.0037169"/>
    </inertial>
    <!-- Elbow flex joint -->
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.05" length="0.095"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="l_forearm_roll_joint" type="continuous">
    <parent link="l_elbow_flex_link"/>
    <child link="l_forearm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_forearm_link">
    <inertial>
      <origin xyz="0.188 0 0" rpy="0 0 0"/>
      <mass value="2.68"/>
      <inertia ixx="0.00335" ixy="0" ixz="0" iyy="0.024544" iyz="0" izz="0.024544"/>
    </inertial>
    <!-- Forearm roll housing -->
    <visual>
      <origin xyz="0.045 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.052" length="0.09"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <!-- Forearm -->
    <visual>
      <origin xyz="0.18 0 0" rpy="0 0 0"/>
      <geometry><box size="0.2 0.085 0.075"/></geometry>
      <material name="pr2_light"/>
    </visual>
    <visual>
      <origin xyz="0.18 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.16 0.05 0.01"/></geometry>
      <material name="pr2_grey"/>
    </visual>
    <!-- Wrist clevis -->
    <visual>
      <origin xyz="0.305 0.037 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.012 0.06"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <visual>
      <origin xyz="0.305 -0.037 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.012 0.06"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0.17 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="0.24"/></geometry>
    </collision>
  </link>

  <joint name="l_wrist_flex_joint" type="revolute">
    <parent link="l_forearm_link"/>
    <child link="l_wrist_flex_link"/>
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.18" upper="0.0" effort="10" velocity="3.078"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_wrist_flex_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.61"/>
      <inertia ixx="0.0004359" ixy="0" ixz="0" iyy="0.0003736" iyz="0" izz="0.0004359"/>
    </inertial>
    <!-- Wrist flex joint -->
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.03" length="0.062"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
    </collision>
  </link>

  <joint name="l_wrist_roll_joint" type="continuous">
    <parent link="l_wrist_flex_link"/>
    <child link="l_wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- The wrist roll link is the F/T sensor adapter (0.0356 m x r 0.0225 m). -->
  <link name="l_wrist_roll_link">
    <inertial>
      <origin xyz="0.0178 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.531e-05" ixy="0" ixz="0" iyy="2.322e-05" iyz="0" izz="2.322e-05"/>
    </inertial>
    <!-- F/T sensor adapter (ATI Mini45) -->
    <visual>
      <origin xyz="0.0178 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.0225" length="0.0356"/></geometry>
      <material name="pr2_red"/>
    </visual>
    <collision>
      <origin xyz="0.0178 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.0225" length="0.0356"/></geometry>
    </collision>
  </link>

  <!-- The sensor weld: reaction forces here are the wrist wrench. -->
  <joint name="l_force_torque_joint" type="fixed">
    <parent link="l_wrist_roll_link"/>
    <child link="l_gripper_palm_link"/>
    <origin xyz="0.0356 0 0" rpy="0 0 0"/>
  </joint>
  <link name="l_gripper_palm_link">
    <inertial>
      <origin xyz="0.066 0 0" rpy="0 0 0"/>
      <mass value="0.58"/>
      <inertia ixx="0.00060417" ixy="0" ixz="0" iyy="0.00093767" iyz="0" izz="0.0013002"/>
    </inertial>
    <!-- Palm -->
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.09 0.07"/></geometry>
      <material name="pr2_light"/>
    </visual>
    <!-- Sensor flange -->
    <visual>
      <origin xyz="0.005 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.035" length="0.01"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <!-- Finger mount -->
    <visual>
      <origin xyz="0.11 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.07 0.05"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <!-- Two fingers above and below the held plank's edge: proximal link, then the pad -->
    <visual>
      <origin xyz="0.135 0 0.024" rpy="0 0.2 0"/>
      <geometry><box size="0.05 0.03 0.01"/></geometry>
      <material name="pr2_grey"/>
    </visual>
    <visual>
      <origin xyz="0.135 0 -0.024" rpy="0 -0.2 0"/>
      <geometry><box size="0.05 0.03 0.01"/></geometry>
      <material name="pr2_grey"/>
    </visual>
    <visual>
      <origin xyz="0.18 0 0.0175" rpy="0 0 0"/>
      <geometry><box size="0.05 0.035 0.015"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <visual>
      <origin xyz="0.18 0 -0.0175" rpy="0 0 0"/>
      <geometry><box size="0.05 0.035 0.015"/></geometry>
      <material name="pr2_dark"/>
    </visual>
    <collision>
      <origin xyz="0.065 0 0" rpy="0 0 0"/>
      <geometry><box size="0.13 0.1 0.05"/></geometry>
    </collision>
  </link>

  <!-- Gripper tool frame: +0.18 m along x from the palm; the plank's robot grip is
       welded here. -->
  <frame name="l_gripper_tool_frame" link="l_gripper_palm_link" xyz="0.18 0 0" rpy="0 0 0"/>

  <transmission name="l_shoulder_pan_trans" type="SimpleTransmission">
    <actuator name="l_shoulder_pan_motor"/>
    <joint name="l_shoulder_pan_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="l_shoulder_lift_trans" type="SimpleTransmission">
    <actuator name="l_shoulder_lift_motor"/>
    <joint name="l_shoulder_lift_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="l_upper_arm_roll_trans" type="SimpleTransmission">
    <actuator name="l_upper_arm_roll_motor"/>
    <joint name="l_upper_arm_roll_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="l_elbow_flex_trans" type="SimpleTransmission">
    <actuator name="l_elbow_flex_motor"/>
    <joint name="l_elbow_flex_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="l_forearm_roll_trans" type="SimpleTransmission">
    <actuator name="l_forearm_roll_motor"/>
    <joint name="l_forearm_roll_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="l_wrist_flex_trans" type="SimpleTransmission">
    <actuator name="l_wrist_flex_motor"/>
    <joint name="l_wrist_flex_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="l_wrist_roll_trans" type="SimpleTransmission">
    <actuator name="l_wrist_roll_motor"/>
    <joint name="l_wrist_roll_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>

  <drake:collision_filter_group name="pr2_left_arm_self">
    <drake:member link="torso_lift_link"/>
    <drake:member link="l_shoulder_pan_link"/>
    <drake:member link="l_shoulder_lift_link"/>
    <drake:member link="l_upper_arm_link"/>
    <drake:member link="l_elbow_flex_link"/>
    <drake:member link="l_forearm_link"/>
    <drake:member link="l_wrist_flex_link"/>
    <drake:member link="l_wrist_roll_link"/>
    <drake:member link="l_gripper_palm_link"/>
    <drake:ignored_collision_filter_group name="pr2_left_arm_self"/>
  </drake:collision_filter_group>
</robot>
