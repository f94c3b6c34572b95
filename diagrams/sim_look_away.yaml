# Limited observability: the equal partner looks away from the ball from t = 8 s to
# t = 25 s (it then holds the plank level); 10 % of the camera's samples drop out.
name: sim_look_away
control_period: 0.25
human:
  role: !EqualPartner {}
  seed: 3
  look_away: [[8.0, 25.0]]
vision:
  dropout_probability: 0.1
  seed: 3
ball:
  initial_d: 0.3
goal_steps: [[0.0, 0.3], [10.0, 0.7]]
