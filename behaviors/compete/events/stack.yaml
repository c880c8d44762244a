# Event 2 of the ROB 550 BotLab competition (course report, section III-E): stack crates with
# the forklift; the report's team "repeatedly stack[ed] 1 crate on top of another crate", the
# second crate "approximately +20cm from the first crate in robot's forward direction".
event: stack
kind: stack
title: "Event 2: crate stacking"
description: >
  Build the tallest stack of crates you can at the arena's place `stack`, as fast as possible.
  A crate still on the fork at the end does not count. The arenas: generated crate arenas
  (`crates:crates=3`, a new layout per seed: crates, their headings and the start drawn from it),
  and the course's own set-up, two crates, the second 0.2 m beyond the first
  (`--worlds sim2d/events/arenas/course_stack.yaml`; its second crate is the stack's base).
mission: stack_crates          # a shipped mission (botlab missions), found wherever botlab is installed
arenas: ["crates:crates=3"]
time_limit_s: 400
randomize: {start_xy_m: 0.02, start_theta_rad: 0.05, crate_xy_m: 0.02, crate_theta_rad: 0.05}   # on top of the layout
rules:
  target: stack              # the place where the stack must stand
  tolerance_m: 0.10          # its bottom crate's centre within this of the target
success:
  - "status == SUCCESS"
  - "stack_complete == 1"    # every crate in one stack at the place (or as many as the fork can stack)
score:
  better: higher
  unit: points
  terms: {stack_height: 10.0, time_s: -0.05, collisions: -1.0}   # 10 per level, -1 per 20 s
report:
  time: time_s
  pose_error: stack_offset_m
  columns: [stack_height, crates_carried]
