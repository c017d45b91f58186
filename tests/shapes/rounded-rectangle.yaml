format: 2
name: rounded-rectangle
description: 60 x 40 mm plate with 5 mm fillets (lines and arcs; curvature jumps at the tangent joints)
curve:
  type: path
  start: [0.03, -0.015]          # on the right edge, going up (counterclockwise)
  pieces:
    - line: [0.03, 0.015]
    - {arc: [0.025, 0.02], centre: [0.025, 0.015]}
    - line: [-0.025, 0.02]
    - {arc: [-0.03, 0.015], centre: [-0.025, 0.015]}
    - line: [-0.03, -0.015]
    - {arc: [-0.025, -0.02], centre: [-0.025, -0.015]}
    - line: [0.025, -0.02]
    - {arc: [0.03, -0.015], centre: [0.025, -0.015]}
