mission: explore_and_return
description: Explore an unknown maze frontier by frontier, then drive home; every clearance is the robot's.
robot: {backend: sim, world: maze_small, seed: 1}    # --world maze:seed=N,rows=5,cols=5 for others
plugins:
  slam: {use: mcl_slam, particles: 600, k1: 0.0005, k2: 0.001}
tree:
  parallel:
    name: Run
    policy: success_on_one
    children:
      - slam: {plugin: slam}                         # service: /pose and /map every tick
      - sequence:
          name: Mission
          memory: true
          children:
            - wait: {name: FirstScans, duration: 1.0}
            - force_success:                         # exploring ends when no frontier is left
                name: Explore
                child:
                  repeat:
                    times: -1
                    child:
                      sequence:
                        name: Step
                        memory: true
                        children:
                          - find_frontier: {}        # clearance: the robot's (0.16 m on the MBot)
                          - force_success:
                              child:
                                sequence:
                                  name: Go
                                  memory: true
                                  children:
                                    - plan_path: {}  # robot_radius: the robot's
                                    - follow_plan: {}
                          - blacklist_frontier: {}   # reached or not: not again
            - plan_path: {name: PlanHome, goal: home}
            - follow_plan: {name: ReturnHome, tolerance: 0.02}
            - stop: {}
expect:
  status: SUCCESS
  within: 600
  max_collisions: 0
  checks:
    - "coverage.fraction >= 0.95"
    - "home_error_m < 0.05"
