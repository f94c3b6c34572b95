# A leading partner: the simulated human holds the plank's far end with both hands and
# rolls the ball toward the goal with twice the equal partner's gains (LeaderPartner's
# default kp, kd in systems/configs.py): it can do the task alone (with the
# PassiveRobot, 0.3 -> 0.7 within +-0.05 in about 3 s); noisy 4 Hz ball vision. Goal
# steps 0.3 -> 0.7 at t = 10 s.
name: sim_leader_partner
control_period: 0.25
human:
  role: !LeaderPartner {}
  seed: 5
vision:
  noise_std: 0.01
  dropout_probability: 0.0
  seed: 5
ball:
  initial_d: 0.3
goal_steps: [[0.0, 0.3], [10.0, 0.7]]
