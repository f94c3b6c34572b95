# The default simulated station: the arm holds the plank, the far end rests in a
# stiff fixture (no human partner), the ball starts at d = 0.3.
name: sim_default
plant_config:
  time_step: 0.01
  discrete_contact_approximation: sap
control_period: 0.25
fixture:
  enabled: true
human:
  role: !NoPartner {}
goal_steps: [[0.0, 0.5]]
