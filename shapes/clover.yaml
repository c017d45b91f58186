format: 1
name: clover
description: four-lobed knob, r = 45 mm / (1 + 0.2 cos 4 phi)
curve:
  type: polar
  r: "4.5/(1 + 0.2*cos(4*phi))"
  scale: 0.01
