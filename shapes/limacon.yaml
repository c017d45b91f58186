format: 1
name: limacon
description: dimpled limacon r = 25 mm + 15 mm cos(phi) (non-convex)
curve:
  type: limacon
  a: 0.015
  b: 0.025
