"""The station's port names (docs/architecture.md, "Station ports"): the one home of the
strings by which the policy side and the stations connect.

Both stations export STATION_INPUTS and STATION_OUTPUTS; the hardware station adds
STATUS_AGE, the simulated one the sim-only ports (a `true_` or `sim_` prefix). The
LeafSystems that produce or read these signals (the sensors, BallVisionEstimator,
SensorimotorState, SafetyFilter, the LCM senders and receivers) declare their ports
with the same names, so a connection by name needs no second copy of the string.
"""

from __future__ import annotations

# Both stations.
EE_VELOCITY_COMMAND = "ee_velocity_command"  # in (3): the action a [x_dot, z_dot, theta_dot]
EE_POSE = "ee_pose"  # out (3): [x, z, theta], measured
WRIST_WRENCH = "wrist_wrench"  # out (6): [tx, ty, tz, fx, fy, fz], F/T sensor frame
BALL_MEASUREMENT = "ball_measurement"  # out (3): [d, d_dot, valid] from vision

# The hardware station only: s since the latest valid robot status and wrench (1).
STATUS_AGE = "status_age"

# The simulated station only (drake_phri/station/sim_station.py's docstring has them all).
TRUE_BALL_STATE = "true_ball_state"  # out (2): [d, d_dot], the ball's true state
SIM_HUMAN_WRENCH = "sim_human_wrench"  # out (6): the partner's wrench on the plank, world
SIM_PLANT_STATE = "sim_plant_state"  # out: the MultibodyPlant's state [q, v]
SIM_BODY_POSES = "sim_body_poses"  # out: the plant's body poses
SIM_BODY_SPATIAL_VELOCITIES = "sim_body_spatial_velocities"  # out: their spatial velocities
SIM_DESIRED_ARM_STATE = "sim_desired_arm_state"  # out (14): [q_d, v_d] from the diff IK
SIM_GOAL = "sim_goal"  # in (1): the goal the simulated human knows (where it has one)

STATION_INPUTS = (EE_VELOCITY_COMMAND,)
STATION_OUTPUTS = (EE_POSE, WRIST_WRENCH, BALL_MEASUREMENT)
