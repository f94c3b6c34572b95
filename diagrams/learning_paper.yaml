# The paper's learning method as written (Ghadirzadeh et al., IROS 2016): zero-mean GPs for
# the forward model and for Q, gamma 0.2, the cost c(s) = [delta_d, d_dot, tau] W_c [...]^T
# alone, one backup of every Q point per iteration through the whole GP, and the action
# search over the box of a. Sizes (T, E, H) are the defaults, as for the default config.
#   drake-phri train --scenario diagrams/sim_equal_partner.yaml --config diagrams/learning_paper.yaml ...
# docs/learning.md has its measured verdict beside the default's.
gamma: 0.2
pose_weights: [0.0, 0.0, 0.0]
action_weights: [0.0, 0.0, 0.0]
d_dot_weight: 0.0
forward_model:
  physics_mean: false
q:
  mean_inputs: []
  bootstrap_through_gp: true
  plan_on_physics_mean: false
  backup_action_range: 1.0
  sweeps: 1
  actions_per_state: 0
  lengthscale_bounds: [0.1, 100.0]
  signal_std_bounds: [0.01, 100.0]
  noise_std_bounds: [0.001, 1.0]
ucb:
  search:
    pivot: false
    deviation_fraction: 1.0
    hold_gain: 0.0
episodes: 30
