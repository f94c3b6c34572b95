# A human partner who only holds the plank (no ball control): with the PassiveRobot
# nobody acts and the ball does not reach the goal; the BallPDController does it alone.
name: sim_passive_partner
control_period: 0.25
human:
  role: !PassivePartner {}
  seed: 2
vision:
  seed: 2
ball:
  initial_d: 0.3
goal_steps: [[0.0, 0.3], [10.0, 0.7]]
