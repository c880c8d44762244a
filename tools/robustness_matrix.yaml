# The events' whole space, as `botlab compete` batches (tools/robustness.py, `make robustness`).
# Each cell: a label, the event, the worlds, the seeds and fixed overrides (--set).
# `seeds` is the full matrix: seeds from 101 on, which no fix was tuned on (the pilot runs and
# every failure looked at used seeds 1-20); `--seeds-per-cell N` runs the first N of each cell.
stack:
  - {label: "1 crate", worlds: "crates:crates=1", seeds: 101-150}
  - {label: "2 crates", worlds: "crates:crates=2", seeds: 101-150}
  - {label: "3 crates", worlds: "crates:crates=3", seeds: 101-150}
  - {label: "4 crates", worlds: "crates:crates=4", seeds: 101-150}
  - {label: "5 crates", worlds: "crates:crates=5", seeds: 101-150}
  - {label: "the course's set-up", worlds: "sim2d/events/arenas/course_stack.yaml", seeds: 101-120}
  - {label: "3 crates, 3 obstacles (3 m)", worlds: "crates:crates=3,side=3,obstacles=3", seeds: 101-150}
maze:
  - {label: "2x2", worlds: "maze:rows=2,cols=2,cell=0.45..0.8,loops=0..0.4", seeds: 101-150}
  - {label: "3x3", worlds: "maze:rows=3,cols=3,cell=0.45..0.8,loops=0..0.4", seeds: 101-150}
  - {label: "4x4", worlds: "maze:rows=4,cols=4,cell=0.45..0.8,loops=0..0.4", seeds: 101-150}
  - {label: "5x5", worlds: "maze:rows=5,cols=5,cell=0.45..0.8,loops=0..0.4", seeds: 101-150}
  - {label: "6x6", worlds: "maze:rows=6,cols=6,cell=0.45..0.8,loops=0..0.4", seeds: 101-150}
speed_run:
  - {label: "nominal", worlds: drive_maze, seeds: 101-120}
  - {label: "wheel slip x2", worlds: drive_maze, seeds: 101-120, set: ["robot.robot.slip=0.02", "robot.robot.turn_slip=0.06"]}
  - {label: "calibration +10 %", worlds: drive_maze, seeds: 101-120, set: ["robot.robot.calibration_error=0.1"]}
  - {label: "calibration -10 %", worlds: drive_maze, seeds: 101-120, set: ["robot.robot.calibration_error=-0.1"]}
  - {label: "lidar noise x2", worlds: drive_maze, seeds: 101-120,
     set: ["robot.lidar.range_noise=0.01", "robot.lidar.range_noise_frac=0.01"]}
