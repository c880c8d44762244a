mission: square
description: >
  Drive a 1 m square four times on odometry alone (report Fig. 4-5), steering on
  gyrodometry (encoders for distance, gyro for heading) while plain wheel odometry runs
  beside it, so the run reports how far each drifted from the truth.
robot: {backend: sim, world: empty, seed: 1}
parameters:
  side: {default: 1.0, unit: m, doc: "side of the square"}
  loops: {default: 4, doc: "times round"}
  speed: {default: 0.3, unit: m/s, doc: "forward speed limit"}
plugins:
  fused: {use: gyrodometry}
  wheels: {use: wheel_odometry}
tree:
  parallel:
    name: Square
    policy: success_on_one
    children:
      - odometry: {name: Gyrodometry, plugin: fused}
      - odometry: {name: WheelOdometry, plugin: wheels, remap: {pose: /pose_encoders}}
      - sequence:
          name: Drive
          memory: true
          children:
            - wait: {name: LearnGyroBias, duration: 3.0}    # still: gyrodometry learns the gyro bias
            - drive_square: {side: $side, loops: $loops, max_speed: $speed}
            - stop: {}
record:
  poses: {gyrodometry: /pose, encoders: /pose_encoders, firmware: /odometry}
expect:
  status: SUCCESS
  within: 120
  final_pose_error: 0.1
  max_collisions: 0
  checks:
    - "poses.gyrodometry.error < 0.5 * poses.encoders.error"
