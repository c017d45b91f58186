format: 1
name: ellipse
description: elliptical disc, 100 mm x 60 mm
curve:
  type: ellipse
  a: 0.05
  b: 0.03
