# The equal partner of sim_equal_partner.yaml with a slower ball-vision loop: the human
# sees the ball 0.4 s late (the default is 0.2 s), so its own corrections lag more;
# noisy 4 Hz ball vision. Goal steps 0.3 -> 0.7 at t = 10 s.
name: sim_delay_partner
control_period: 0.25
human:
  role: !EqualPartner {}
  delay: 0.4
  seed: 4
vision:
  noise_std: 0.01
  dropout_probability: 0.0
  seed: 4
ball:
  initial_d: 0.3
goal_steps: [[0.0, 0.3], [10.0, 0.7]]
