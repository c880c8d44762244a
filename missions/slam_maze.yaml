mission: slam_maze
description: >
  Full SLAM in the drive_maze arena from the sim's default noise: map the maze while driving
  its route three times (three and a half minutes), steering on the SLAM pose. The run reports the
  absolute trajectory error against the truth (report Table V) and how well the map matches
  the arena's walls.
robot: {backend: sim, world: drive_maze, seed: 1}
parameters:
  particles: {default: 1000, doc: "particle count"}
  speed: {default: 0.3, unit: m/s}
plugins:
  # k1/k2 tuned to the MBot's odometry (1 % slip); the report's 0.005 / 0.025 spread the
  # particles by ~3 cm per scan, and the map then drifts with them (ATE 2.5-3 cm).
  slam: {use: mcl_slam, mode: full, particles: $particles, k1: 0.0005, k2: 0.001}
tree:
  parallel:
    name: SlamMaze
    policy: success_on_one
    children:
      - slam: {plugin: slam}
      - sequence:
          name: Route
          memory: true
          children:
            - wait: {name: FirstScans, duration: 1.0}
            - follow_path:
                name: Lap1
                waypoints: [cp1, cp2, cp3, cp4, cp3, cp2, cp1, home]
                max_speed: $speed
            - follow_path:
                name: Lap2
                waypoints: [cp1, cp2, cp3, cp4, cp3, cp2, cp1, home]
                max_speed: $speed
            - follow_path:
                name: Lap3
                waypoints: [cp1, cp2, cp3, cp4, cp3, cp2, cp1, home]
                max_speed: $speed
            - stop: {}
expect:
  status: SUCCESS
  within: 300
  max_collisions: 0
  checks:
    - "ate.rms < 0.03"
    - "map_accuracy.precision >= 0.95"
    - "map_accuracy.recall >= 0.95"
