# The real PR2 (or `drake-phri emulate-robot` standing in for it) behind LCM.
# Protocol: docs/hardware_protocol.md. The same file configures both sides: the
# emulator simulates the task below; run-hardware uses the bus, the limits and the goal.
name: hardware_pr2
hardware: true
control_period: 0.25
command_limits:
  max_velocity: [0.1, 0.1, 0.2]
lcm:
  url: "udpm://239.241.129.92:20185?ttl=0"
  command_channel: PHRI_EE_TWIST_COMMAND
  status_channel: PHRI_ROBOT_STATUS
  wrench_channel: PHRI_WRIST_WRENCH
  ball_channel: PHRI_BALL_MEASUREMENT
  command_rate: 200.0
  status_rate: 100.0
  status_timeout: 0.1
  ball_timeout: 0.75
  command_timeout: 0.1
  first_status_timeout: 10.0
  silence_timeout: 1.0
safety:
  max_wrist_force: 60.0
# What the emulator simulates (ignored by run-hardware): the human partner holds the
# far end as an equal partner; the vision samples the ball at 4 Hz.
fixture:
  enabled: false
human:
  role: !EqualPartner {}
vision:
  period: 0.25
  noise_std: 0.01
goal_steps: [[0.0, 0.5]]
