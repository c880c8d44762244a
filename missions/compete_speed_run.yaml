mission: compete_speed_run
description: >
  The course's event 1 as the competition runs it (`botlab compete speed_run`): full SLAM maps
  the arena on a first lap through the checkpoints; then the map is frozen and the timed lap
  drives them again localized in it, and ends at home. Both laps use the pursuit controller
  (through the checkpoints without stopping, turning on the spot only at cp4 where the route
  reverses). The timed lap runs at the limits the robot allows; the mapping lap at 0.5 m/s and
  the course's 2 pi / 3 rad/s turn rate: in sim the map is as good at full speed, but on the
  emulated robot, whose lidar and telemetry reach the host with real delays, turns on the spot at
  pi rad/s while mapping twisted the map by up to 0.8 rad. The SLAM sensor model is sharp
  (sigma_hit one grid cell, 0.025 m, instead of the course's 0.075 m): checkpoint errors went
  from 2-5 cm to about 2 cm. The event (behaviors/compete/events/speed_run.yaml) judges it, so it has no
  expect: block (it is not a pytest case).
robot: {backend: sim, world: drive_maze, seed: 1}
parameters:
  controller: {default: pursuit, doc: "path follower of both laps: turn_drive, smooth or pursuit"}
  # 0.68 m/s: the right motor of Table II saturates near 0.69 m/s driving straight; the host's
  # safety layer scales any command that asks more (curvature kept), in turns too.
  map_speed: {default: 0.5, unit: m/s, doc: "speed limit of the mapping lap"}
  speed: {default: 0.68, unit: m/s, doc: "speed limit of the timed lap"}
  turn_rate: {default: 3.14159, unit: rad/s, doc: "turn rate limit of the timed lap"}
  accel: {default: 1.5, unit: m/s^2, doc: "forward acceleration limit of the timed lap"}
  turn_accel: {default: 12.0, unit: rad/s^2, doc: "turn acceleration limit of the timed lap"}
  map_accel: {default: 1.5, unit: m/s^2, doc: "forward acceleration limit of the mapping lap"}
  map_turn_rate: {default: 2.0944, unit: rad/s, doc: "turn rate limit of the mapping lap"}
  map_turn_accel: {default: 6.0, unit: rad/s^2, doc: "turn acceleration limit of the mapping lap"}
  tolerance: {default: 0.02, unit: m, doc: "checkpoint reached within"}
  particles: {default: 500, doc: "SLAM particle count"}
plugins:
  slam: {use: mcl_slam, mode: full, particles: $particles, k1: 0.0005, k2: 0.001, sigma_hit: 0.025}
tree:
  parallel:
    name: SpeedRun
    policy: success_on_one
    children:
      - slam: {plugin: slam}
      - sequence:
          name: Laps
          memory: true
          children:
            - wait: {name: FirstScans, duration: 1.0}
            - follow_path:
                name: MappingLap
                waypoints: [cp1, cp2, cp3, cp4, cp3, cp2, cp1, home]
                controller: $controller
                max_speed: $map_speed
                max_turn_rate: $map_turn_rate
                max_accel: $map_accel
                max_turn_accel: $map_turn_accel
                tolerance: $tolerance
            - freeze_map: {plugin: slam}
            - follow_path:
                name: TimedLap
                waypoints: [cp1, cp2, cp3, cp4, cp3, cp2, cp1, home]
                controller: $controller
                max_speed: $speed
                max_turn_rate: $turn_rate
                max_accel: $accel
                tolerance: $tolerance
                approach_gain: 3.0
                max_turn_accel: $turn_accel
            - stop: {}
