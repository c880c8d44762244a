# An empty 4 m x 4 m arena: a closed wall around open floor. Good for driving tests.
world: empty
description: "Empty 4 m x 4 m arena, the robot at its centre facing +x."
wall_thickness: 0.05
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0]]
places:
  home: [0.0, 0.0, 0.0]
checkpoints: [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], home]
