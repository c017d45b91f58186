format: 2
name: rounded-rectangle
description: imported from rounded-rectangle.dxf
curve:
  type: path
  start: [0.03, -0.015]
  pieces:
  - line: [0.03, 0.015]
  - arc: [0.025, 0.02]
    centre: [0.025, 0.015]
  - line: [-0.025, 0.02]
  - arc: [-0.03, 0.015]
    centre: [-0.025, 0.015]
  - line: [-0.03, -0.015]
  - arc: [-0.025, -0.02]
    centre: [-0.025, -0.015]
  - line: [0.025, -0.02]
  - arc: [0.03, -0.015000000000000003]
    centre: [0.025, -0.015]
