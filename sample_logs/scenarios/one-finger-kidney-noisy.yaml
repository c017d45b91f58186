# one finger on a stationary non-convex object, realistic noise, unsynchronized jittered streams
shape: ../../shapes/kidney.yaml
duration: 3.0
fingers:
  - {radius: 0.006, start: 0.16, omega: 2.2}
rates: {contact: 100, angle: 250}
noise: {u: 0.004, angle: 0.0005}
jitter: 0.0005
seed: 2
