# Event 1 of the ROB 550 BotLab competition (course report, section III-E): "our team's robot
# successfully mapped the convex arena in the initial run, taking over 38 seconds. Leveraging
# this map, the subsequent speed run was completed in 28 seconds ... pose error within 5 cm."
event: speed_run
kind: speed_run
title: "Event 1: speed run"
description: >
  A mapping lap of the arena, then the timed lap: every checkpoint in order and back home, as
  fast as possible. Missed checkpoints and collisions cost seconds; the true pose error at each
  checkpoint is measured. Only the timed lap is timed.
mission: compete_speed_run          # a shipped mission (botlab missions), found wherever botlab is installed
arenas: [drive_maze]
time_limit_s: 180
randomize: {start_xy_m: 0.03, start_theta_rad: 0.05}
rules:
  timed_lap: last            # the node that drives the timed lap (last part of its tree path), or last
  mapping_lap: previous      # the mapping lap: a node name, previous (the lap before), or none
success:
  - "status == SUCCESS"
  - "checkpoints_missed == 0"
  - "checkpoint_error_max_m <= 0.05"
  - "collisions == 0"
score:
  better: lower
  unit: s
  terms: {timed_lap_s: 1.0, checkpoints_missed: 10.0, collisions: 5.0}
report:
  time: timed_lap_s
  pose_error: checkpoint_error_max_m
  columns: [mapping_lap_s, checkpoints_missed, checkpoint_error_mean_m]
