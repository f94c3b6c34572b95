# The collaborative task of the paper: a simulated human with an equal role holds the
# plank's far end (d = 1) with both hands and rolls the ball toward the same goal as
# the robot; noisy 4 Hz ball vision. Goal steps 0.3 -> 0.7 at t = 10 s.
name: sim_equal_partner
control_period: 0.25
human:
  role: !EqualPartner {}
  seed: 1
vision:
  noise_std: 0.01
  dropout_probability: 0.0
  seed: 1
ball:
  initial_d: 0.3
goal_steps: [[0.0, 0.3], [10.0, 0.7]]
