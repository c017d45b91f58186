format: 1
name: nurbs-lobe
description: NURBS lobe with a shallow notch, non-uniform knots and weights (as exported by CAD)
curve:
  type: bspline
  degree: 3
  control_points: [[0.04, 0.0], [0.03, 0.025], [0.0, 0.035], [-0.03, 0.025],
                   [-0.04, 0.0], [-0.025, -0.03], [0.0, -0.01], [0.025, -0.03]]
  weights: [1.0, 1.5, 1.0, 1.2, 1.0, 1.0, 0.8, 1.0]
  knots: [0.0, 1.0, 2.0, 3.5, 4.5, 5.5, 6.0, 6.5, 8.0]
