"""The benchmarks that `botlab bench TARGET` runs (behaviors.cli.bench wires them), each judging
its figures against named targets (`targets`: `Target`, `--target NAME=VALUE`):

* `sim`: the simulator's real-time factor through the HAL, and the lidar cast against its peers;
* `runner`: the botlab runner's ticks per second against bare py_trees;
* `slam`: particle-filter update times (report Table IV) and the mapper's scans per second;
* `planning`: A* against networkx and pyastar2d, and the course's astar_test;
* `replay`: full SLAM on the course's real logs (docs/slam.md's table);
* `vision`: AprilTag detection and pose accuracy of both backends on sim2d frames;
* `serial`: the Pico serial link's latency and throughput (emulator, or a robot with --port);
* `emulated`: the speed run on the emulated robot in real time, scored on the true poses.

The viewer's bench is `behaviors.viewer.bench` and compete's `behaviors.compete.bench`, beside
what they measure. Each bench returns (payload, human text) and prints nothing but progress;
the command prints the result and sets the exit status.

This package's `__init__` imports nothing: `botlab bench runner` does not load OpenCV.
"""
