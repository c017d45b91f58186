"""Every default a user can change, in one place (light: the command line imports it).

The library's keyword arguments and the CLI's options both take their defaults
from here, so the two never disagree.
"""

from __future__ import annotations

__all__ = [
    "FRICTION",
    "GAIN_SIGMA",
    "LATENCY_SIGMA",
    "LM_STARTS",
    "MAX_CANDIDATES",
    "MAX_OMEGA",
    "MIN_CONSISTENT",
    "NOISE_ANGLE",
    "NOISE_U",
    "RADIUS_SIGMA",
    "RESOLUTION",
    "SEPARATION",
]

#: Grid samples over the perimeter: a cell of ~20 um on a 30 cm outline.
RESOLUTION = 16384
#: Sensor noise assumed when neither the log nor the caller gives it (rad, 1 sigma).
NOISE_U = 0.005
NOISE_ANGLE = 0.001
#: Refuse (too little information) when the candidates are as ambiguous as this many.
MAX_CANDIDATES = 20
#: Fraction of the readings' span that must fit for a slip to be reported.
MIN_CONSISTENT = 0.2
#: Random starts of the Levenberg-Marquardt baseline (``method="lm"``).
LM_STARTS = 100
#: Relative 1-sigma of a fingertip's effective radius when neither the log nor
#: the caller states it: a compliant fingertip rolls a few percent off its
#: nominal radius, and a radius error taken as zero gives confident wrong
#: locations (docs/results.md, "The effective radius"); 0 is the papers' exact model.
RADIUS_SIGMA = 0.03
#: 1-sigma (s) of each contact stream's latency behind the finger angles when
#: neither the log nor the caller states it: tactile pipelines lag the encoders
#: by up to tens of milliseconds, and a lag taken as zero gives confident wrong
#: two-finger locations where the speeds change (docs/results.md, "Latency");
#: 0 takes the streams as synchronized.
LATENCY_SIGMA = 0.01
#: 1-sigma of each contact angle's gain (u recorded as (1 + g) u) when the caller
#: does not state it: a tactile sensor's angle scale is calibrated to about 1 %,
#: and a 3 % gain taken as zero gave a one-finger location 58 sigma off
#: (docs/robustness.md); 0 takes u's scale as exact.
GAIN_SIGMA = 0.01
#: Coulomb friction coefficient of the fingertips.
FRICTION = 0.5
#: Fastest finger turn a plan may command, rad/s.
MAX_OMEGA = 5.0
#: Margin (in standard deviations of a rejected candidate's chi2 beyond the
#: acceptance limit) a roll must give every pair of candidates (``next-roll``).
SEPARATION = 5.0
