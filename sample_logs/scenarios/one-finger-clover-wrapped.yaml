# one finger on a four-lobed knob, rolling forward then back; encoder angles wrap at +-pi
shape: ../../shapes/clover.yaml
duration: 4.0
fingers:
  - radius: 0.008
    start: {fraction: 0.1}
    omega: [[0.0, 3.0], [2.5, 3.0], [3.0, -2.0], [4.0, -2.0]]
rates: {contact: 100, angle: 250}
noise: {u: 0.004, angle: 0.0005}
wrap_angles: true
seed: 3
