# one finger on the plate (straight edges and fillets): up the right edge, over the
# top-right fillet, along the top edge and into the top-left fillet; realistic noise
shape: ../../shapes/rounded-rectangle.yaml
duration: 4.0
fingers:
  - {radius: 0.006, start: 0.015, omega: 3.5}
rates: {contact: 100, angle: 250}
noise: {u: 0.004, angle: 0.0005}
jitter: 0.0005
seed: 11
