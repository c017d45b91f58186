# one finger on a stationary convex object, noise-free
shape: ../../shapes/ellipse.yaml
duration: 3.0
fingers:
  - {radius: 0.006, start: 0.05, omega: 2.0}
seed: 1
