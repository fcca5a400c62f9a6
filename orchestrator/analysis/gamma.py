"""The Gamma study (paper Fig. 3): where the redefined output y_G = theta + Gamma*alpha
stops being minimum phase, and what that costs in input gain.  The zeros
themselves are computed in :mod:`components.zeros` (the TTARC block uses them too).
"""
from __future__ import annotations

from components.onemode import one_mode
from components.params import Physical
from components.zeros import gamma_star, input_gain, max_zero_real_part, zeros

__all__ = ["gamma_star", "gamma_star_one_mode", "input_gain", "max_zero_real_part", "zeros"]


def gamma_star_one_mode(p: Physical = Physical()) -> float:
    return one_mode(p).gamma_star
