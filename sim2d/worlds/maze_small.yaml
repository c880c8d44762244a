# A small maze of 0.6 m cells, 4 x 3 cells (2.4 m x 1.8 m), walls 0.03 m thick,
# in the style of the course's maze event. The start is the lower-left cell.
#
#   y=1.8 +-----------------+-----+
#         |                 |     |
#   y=1.2 +     +-----+     +     +
#         |     |     |           |
#   y=0.6 +     +     +-----+     +
#         |  S        |  c        |
#   y=0.0 +-----------+-----------+
#        x=0   0.6   1.2   1.8   2.4     (c: crate 0, pallet facing -x)
world: maze_small
description: "Small 4 x 3 maze of 0.6 m cells, start in the lower-left cell, exit-free (explore and return)."
wall_thickness: 0.03
start: [0.3, 0.3, 0.0]
walls:
  - polyline: [[0.0, 0.0], [2.4, 0.0], [2.4, 1.8], [0.0, 1.8], [0.0, 0.0]]
  - polyline: [[0.6, 0.6], [0.6, 1.2], [1.2, 1.2], [1.2, 0.6]]
  - segment: [[1.2, 0.0], [1.2, 0.6]]
  - segment: [[1.2, 0.6], [1.8, 0.6]]
  - segment: [[1.8, 1.2], [1.8, 1.8]]
places:
  home: [0.3, 0.3, 0.0]
  far_corner: [2.1, 1.5]
checkpoints: [[0.3, 1.5], [1.5, 1.5], [1.5, 0.9], [2.1, 0.9], [2.1, 0.3], [2.1, 1.5]]
crates:
  - {id: 0, pose: [1.5, 0.3, 3.14159], size: 0.15}
