mission: maze_explore
description: >
  The course's event 3: explore an unknown maze with full SLAM, frontier by frontier, until no
  reachable frontier is left, then return home. Exploration is a subtree of ordinary nodes, so
  every choice (frontier picked, plan failed, frontier blacklisted, done) is in the trace.
  Run it on generated mazes with --world maze:seed=N.
robot: {backend: sim, world: maze_small, seed: 1}
parameters:
  speed: {default: 0.25, unit: m/s}
  radius: {default: 0.16, unit: m, doc: "clearance of planned paths (robot radius 0.1 m + margin)"}
plugins:
  slam: {use: mcl_slam, mode: full, particles: 600, k1: 0.0005, k2: 0.001}
subtrees:
  explore_step:
    sequence:
      name: ExploreStep
      memory: true
      children:
        - find_frontier: {clearance: $radius}
        - force_success:
            name: TryFrontier
            child:
              sequence:
                name: GoToFrontier
                memory: true
                children:
                  - plan_path: {robot_radius: $radius}
                  - follow_plan: {robot_radius: $radius, max_speed: $speed}
        - blacklist_frontier: {name: MarkTried}        # reached or not: not again
tree:
  parallel:
    name: MazeExplore
    policy: success_on_one
    children:
      - slam: {plugin: slam}
      - sequence:
          name: Mission
          memory: true
          children:
            - wait: {name: FirstScans, duration: 1.0}
            - force_success:
                name: Explore
                child:
                  repeat:
                    times: -1
                    child: {subtree: {ref: explore_step}}
            - plan_path: {name: PlanHome, goal: home, robot_radius: $radius}
            - follow_plan: {name: ReturnHome, robot_radius: $radius, max_speed: $speed, tolerance: 0.02}
            - stop: {}
expect:
  status: SUCCESS
  within: 600
  max_collisions: 0
  checks:
    - "coverage.fraction >= 0.95"
    - "home_error_m < 0.05"
