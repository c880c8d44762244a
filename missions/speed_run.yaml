mission: speed_run
description: >
  The course's event 1 on odometry alone: drive the arena's checkpoints as fast as the
  limits allow, then return to the start.
robot: {backend: sim, world: drive_maze, seed: 1}
parameters:
  # 0.6 m/s, not the 0.8 m/s safety limit: with the report's Table II calibration the right
  # motor saturates (duty 1) near 0.69 m/s, and a saturated wheel curves the robot off its line.
  speed: {default: 0.6, unit: m/s, doc: "forward speed limit"}
  turn_rate: {default: 3.14159, unit: rad/s, doc: "turn rate limit"}
  accel: {default: 1.0, unit: m/s^2, doc: "forward acceleration limit"}
  tolerance: {default: 0.02, unit: m, doc: "checkpoint reached within"}
plugins:
  fused: {use: gyrodometry}
tree:
  parallel:
    name: SpeedRun
    policy: success_on_one
    children:
      - odometry: {plugin: fused}
      - sequence:
          name: Laps
          memory: true
          children:
            - wait: {name: LearnGyroBias, duration: 3.0}
            - follow_path:
                name: Checkpoints
                waypoints: [cp1, cp2, cp3, cp4, cp3, cp2, cp1, home]
                max_speed: $speed
                max_turn_rate: $turn_rate
                max_accel: $accel
                tolerance: $tolerance
                approach_gain: 3.0
                max_turn_accel: 6.0
            - stop: {}
expect:
  status: SUCCESS
  within: 90
  final_pose_error: 0.05
  max_collisions: 0
  checks:
    - "waypoints_reached == 8"
    - "waypoint_true_error_max_m < 0.05"
