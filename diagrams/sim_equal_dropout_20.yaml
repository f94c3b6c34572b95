# The equal partner's task (sim_equal_partner.yaml) with the camera dropping 0.20 of its
# samples (independently, vision.seed): the sweep of docs/seed_sweep_dropout.md.
name: sim_equal_dropout_20
control_period: 0.25
human:
  role: !EqualPartner {}
  seed: 1
vision:
  noise_std: 0.01
  dropout_probability: 0.20
  seed: 1
ball:
  initial_d: 0.3
goal_steps: [[0.0, 0.3], [10.0, 0.7]]
