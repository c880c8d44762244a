mission: there_and_back
description: Drive to a point, wait, come home, on gyrodometry.
robot: {backend: sim, world: empty, seed: 3}      # defaults; --world/--seed/--set override
parameters:
  goal_x: {default: 1.0, unit: m, doc: "how far to go"}
plugins:
  fused: {use: gyrodometry}                       # an algorithm instance, by name
tree:
  parallel:
    name: Run
    policy: success_on_one                        # required: when the parallel succeeds
    children:
      - odometry: {plugin: fused}                 # service: publishes /pose every tick
      - sequence:
          name: Task
          memory: true                            # required on sequence and selector
          children:
            - wait: {duration: 2.0}               # standing still: the gyro bias is learnt
            - drive_to: {goal: [$goal_x, 0.0], max_speed: 0.4}
            - drive_to: {goal: home}              # a place of the world
            - stop: {}
record:
  poses: {fused: /pose, firmware: /odometry}      # reported with their errors in summary.json
expect:
  status: SUCCESS
  within: 60                                      # seconds of robot time
  final_pose_error: 0.05                          # metres, /pose against the true pose (sim)
  checks:
    - "poses.fused.error <= poses.firmware.error"
