# The default simulated station: the arm holds the plank, the far end rests in a
# stiff fixture (no human partner), the ball starts at d = 0.3.
name: sim_default
time_step: 0.01
control_period: 0.25
fixture:
  enabled: true
human:
  role: none
goal_steps: [[0.0, 0.5]]
