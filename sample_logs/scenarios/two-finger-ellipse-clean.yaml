# two fingers on a free convex object, noise-free
shape: ../../shapes/ellipse.yaml
duration: 3.0
object: {free: true, omega: 0.25}
fingers:
  - {radius: 0.006, start: 0.02, omega: 2.0}
  - {radius: 0.006, start: 0.15, omega: -1.6}
seed: 4
