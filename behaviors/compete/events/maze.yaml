# Event 3 of the ROB 550 BotLab competition (course report, section III-E): "we successfully
# completed the task using exploration and autonomously returned to the home position".
event: maze
kind: maze
title: "Event 3: maze exploration"
description: >
  Explore an unknown maze until the map covers the free space reachable from the start, then
  return home. Scored on time, with seconds added for the part of the maze not mapped, the
  distance from home at the end and collisions.
mission: maze_explore          # a shipped mission (botlab missions), found wherever botlab is installed
arenas: [maze_small, "maze:rows=3,cols=3"]    # a maze spec without seed= is a new maze per episode
time_limit_s: 600
randomize: {start_xy_m: 0.03, start_theta_rad: 0.1}
success:
  - "status == SUCCESS"
  - "coverage >= 0.90"
  - "home_error_m <= 0.10"
  - "collisions == 0"
score:
  better: lower
  unit: s
  terms: {time_s: 1.0, uncovered: 300.0, home_error_m: 100.0, collisions: 5.0}
report:
  time: time_s
  pose_error: pose_error_m
  columns: [coverage, home_error_m]
