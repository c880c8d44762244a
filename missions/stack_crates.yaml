mission: stack_crates
description: >
  The course's event 2, generalized: find every crate in the arena by its AprilTag, wherever it
  stands, and stack them all into one stack at the arena's `stack` place. One crate at a time:
  look around for a crate not yet stacked (turning on the spot, then from each side of every
  obstacle on the lidar map that no crate explains: a tag shows on one side only), plan a path to the front of its pallet on the map the
  lidar builds, align on the tag, drive the fork in and lift (a lift that comes up empty backs
  off and tries again), carry it to the stack, set it down on top, back off. Crates stand at
  seeded random places: run it on other arenas with --world crates:seed=N,crates=K. It ends
  when every crate it knows of is in the stack and it has looked everywhere a crate could hide
  (or, with --set crates=K, as soon as the K crates the arena holds are in the stack). A crate
  already standing at the stack place is the stack's base. The pose is full SLAM's (dead
  reckoning drifts over the minutes a search lasts).
robot: {backend: sim, world: "crates:seed=1,crates=3", seed: 1, camera_rate: 5.0}
parameters:
  crates: {default: null, doc: "how many crates the arena holds, when known (null: look until nothing is left to look at)"}
  speed: {default: 0.2, unit: m/s}
  radius: {default: 0.13, unit: m, doc: "clearance of planned paths (robot radius 0.1 m + margin)"}
  carry_radius: {default: 0.28, unit: m, doc: "clearance of the path with a crate on the tines: the circle its far corner sweeps (0.25 m) + margin; where there is no such path, radius"}
plugins:
  slam: {use: mcl_slam, mode: full, particles: 600, k1: 0.0005, k2: 0.001}
subtrees:
  find:
    selector:
      name: Find
      memory: true
      children:
        - find_crate: {}                                 # turn on the spot
        - retry:                                         # then look at what the lidar mapped
            attempts: 12
            child:
              sequence:
                name: LookAround
                memory: true
                children:
                  - crate_lookout: {robot_radius: $radius, unknown: free}   # FAILURE: nothing left to look at
                  - force_success:                       # on the way a tag may show up anyway
                      child:
                        sequence:
                          memory: true
                          children:
                            - plan_path: {robot_radius: $radius, unknown: free, remap: {goal: /lookout}}
                            - follow_plan: {robot_radius: $radius, unknown: free, max_speed: $speed, tolerance: 0.08}
                  - find_crate: {remap: {face: /lookout}}        # the short way round to the obstacle first
  pick:
    retry:
      attempts: 3
      child:
        selector:
          name: PickOrRecover
          memory: true
          children:
            - sequence:
                name: Pick
                memory: true
                children:
                  - lower_fork: {}
                  - crate_approach: {of: target, distance: 0.35, robot_radius: $radius}
                  - plan_path: {robot_radius: $radius, unknown: free, remap: {goal: /approach}}
                  - follow_plan: {robot_radius: $radius, unknown: free, max_speed: $speed, tolerance: 0.08}
                  - align_to_tag: {standoff: 0.2}
                  - insert_fork: {distance: 0.11}
                  - lift_crate: {}
            - force_failure:                             # missed: back off, then try again
                child:
                  sequence:
                    memory: true
                    children:
                      - back_off: {distance: 0.2}
                      - lower_fork: {}
  place:
    retry:
      attempts: 3
      child:
        selector:
          name: PlaceOrRecover
          memory: true
          children:
            - sequence:
                name: Place
                memory: true
                children:
                  - crate_approach: {of: stack, distance: 0.3, robot_radius: $radius}
                  # The crate sticks out 0.24 m ahead and hides what is ahead of it from the
                  # lidar (the scan guard cannot stop it): the path keeps the circle it sweeps
                  # clear on the map, and only where no such path exists the robot's clearance.
                  - selector:
                      name: CarryPath
                      memory: true
                      children:
                        - sequence:
                            memory: true
                            children:
                              - plan_path: {robot_radius: $carry_radius, unknown: free, remap: {goal: /approach}}
                              - follow_plan: {robot_radius: $carry_radius, unknown: free, max_speed: $speed,
                                              tolerance: 0.08, scan_guard: false}
                        - sequence:
                            memory: true
                            children:
                              - plan_path: {robot_radius: $radius, unknown: free, remap: {goal: /approach}}
                              - follow_plan: {robot_radius: $radius, unknown: free, max_speed: $speed,
                                              tolerance: 0.08, scan_guard: false}
                  - place_on: {}
            - force_failure:
                child: {back_off: {distance: 0.25}}
  stack_one:
    sequence:
      name: StackOne
      memory: true
      children:
        - subtree: {ref: find}
        - subtree: {ref: pick}
        - back_off: {distance: 0.15}
        - subtree: {ref: place}
        - back_off: {distance: 0.25}
        - lower_fork: {}
tree:
  parallel:
    name: StackCrates
    policy: success_on_one
    children:
      - slam: {plugin: slam}
      - track_crates: {}
      - sequence:
          name: Mission
          memory: true
          children:
            - wait: {name: FirstLook, duration: 1.0}
            - retry:                                     # one crate per attempt, until the stack is complete
                attempts: 30
                child:
                  selector:
                    name: StackAll
                    memory: true
                    children:
                      - stack_complete: {count: $crates}
                      - force_failure: {child: {subtree: {ref: stack_one}}}
            - stop: {}
expect:
  status: SUCCESS
  within: 400
  max_collisions: 0                # touching a crate with the fork in its pallet is docking, not a collision
  checks:
    - "stack.height == min(len(crates), stack.capacity)"   # every crate in one stack (as many as the fork can)
    - "stack.distance_to_place_m < 0.3"          # at the stack place
