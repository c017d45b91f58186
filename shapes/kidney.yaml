format: 1
name: kidney
description: cam with one concavity (closed cubic spline)
curve:
  type: spline
  points: [[0.05, 0.0], [0.04, 0.03], [0.0, 0.04], [-0.035, 0.03],
           [-0.05, 0.0], [-0.03, -0.03], [0.0, -0.012], [0.03, -0.035]]
  parameterization: chord
