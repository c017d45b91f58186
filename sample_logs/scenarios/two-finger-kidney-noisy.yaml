# two fingers on a free non-convex object, realistic noise, unsynchronized jittered streams
shape: ../../shapes/kidney.yaml
duration: 3.0
object: {free: true, omega: [[0.0, 0.2], [3.0, 0.35]]}
fingers:
  - {radius: 0.006, start: 0.03, omega: 2.0}
  - {radius: 0.005, start: 0.19, omega: -1.9}
rates: {contact: 100, angle: 250}
noise: {u: 0.004, angle: 0.0005}
jitter: 0.0005
seed: 5
