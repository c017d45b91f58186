format: 1
name: cam
description: convex cubic B-spline cam (uniform knots)
curve:
  type: bspline
  degree: 3
  control_points: [[0.045, 0.0], [0.035, 0.03], [0.0, 0.038], [-0.03, 0.028],
                   [-0.04, 0.0], [-0.028, -0.026], [0.0, -0.032], [0.034, -0.028]]
