"""Square-wave reference whose transitions follow a trapezoidal velocity profile.

The wave starts at ``y_low``; transition ``k`` (k = 0, 1, ...) starts at
``t_first + k*half_period`` and moves to ``y_high`` for even ``k`` and back to
``y_low`` for odd ``k``.  Each move accelerates at ``a_max`` up to ``v_max``,
coasts, and brakes at ``a_max``; a move too short to reach ``v_max`` becomes
triangular (peak speed ``sqrt(D a_max)``).

Outputs are evaluated analytically from the piecewise-quadratic position, so
``y_d``, ``dy_d`` and ``ddy_d`` are exact derivatives of each other at any
time, with no integrator state (the block needs no FMU state beyond its
parameters).  At the instants where ``ddy_d`` jumps, the value of the phase
that starts there is returned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Profile:
    """One move of length ``D >= 0``: accelerate ``t_a``, coast ``t_c``, brake ``t_a``."""

    D: float
    a: float
    v_peak: float
    t_a: float
    t_c: float
    duration: float = field(init=False)  # 2 t_a + t_c, a field: at() reads it every step

    def __post_init__(self):
        object.__setattr__(self, "duration", 2.0 * self.t_a + self.t_c)  # frozen

    @property
    def triangular(self) -> bool:
        return self.t_c == 0.0

    @classmethod
    def make(cls, D: float, v_max: float, a_max: float) -> Profile:
        if D * a_max >= v_max * v_max:  # long enough to reach v_max
            t_a = v_max / a_max
            return cls(D, a_max, v_max, t_a, D / v_max - t_a)
        t_a = math.sqrt(D / a_max)
        return cls(D, a_max, a_max * t_a, t_a, 0.0)

    def at(self, tau: float) -> tuple[float, float, float]:
        """Distance covered, speed and acceleration ``tau`` seconds into the move."""
        a, t_a = self.a, self.t_a
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau < t_a:
            return 0.5 * a * tau * tau, a * tau, a
        t_b = t_a + self.t_c  # braking starts
        if tau < t_b:
            return 0.5 * a * t_a * t_a + self.v_peak * (tau - t_a), self.v_peak, 0.0
        r = self.duration - tau  # time left
        if r > 0.0:
            return self.D - 0.5 * a * r * r, a * r, -a
        return self.D, 0.0, 0.0


@dataclass(frozen=True)
class TrajectoryDefaults:
    """The parameters' defaults: the model's and the FMU's start values (fmu.py reads them here)."""

    y_low: float = 0.0
    y_high: float = math.radians(-40.0)
    v_max: float = math.radians(80.0)
    a_max: float = math.radians(240.0)
    t_first: float = 1.0
    half_period: float = 2.0


DEFAULTS = TrajectoryDefaults()


class TrajectoryModel:
    def __init__(self, y_low: float = DEFAULTS.y_low, y_high: float = DEFAULTS.y_high,
                 v_max: float = DEFAULTS.v_max, a_max: float = DEFAULTS.a_max,
                 t_first: float = DEFAULTS.t_first, half_period: float = DEFAULTS.half_period):
        for name, v in (("y_low", y_low), ("y_high", y_high), ("v_max", v_max), ("a_max", a_max),
                        ("t_first", t_first), ("half_period", half_period)):
            if not math.isfinite(v):
                raise ValueError(f"parameter {name} = {v!r} is not finite")
        if v_max <= 0:
            raise ValueError(f"parameter v_max = {v_max!r} must be > 0")
        if a_max <= 0:
            raise ValueError(f"parameter a_max = {a_max!r} must be > 0")
        if half_period <= 0:
            raise ValueError(f"parameter half_period = {half_period!r} must be > 0")
        self.y_low, self.y_high = float(y_low), float(y_high)
        self.t_first, self.half_period = float(t_first), float(half_period)
        self.profile = Profile.make(abs(self.y_high - self.y_low), float(v_max), float(a_max))
        # (start, direction, end) of the even moves (from y_low) and of the odd ones
        up = 1.0 if self.y_high >= self.y_low else -1.0
        down = 1.0 if self.y_low >= self.y_high else -1.0
        self._moves = ((self.y_low, up, self.y_high), (self.y_high, down, self.y_low))
        # a move must end before the next starts, else the wave is not a square wave
        if not self.profile.duration < self.half_period:
            raise ValueError(f"parameter half_period = {half_period!r} s must exceed the move duration "
                             f"{self.profile.duration:.6g} s (|y_high - y_low| with v_max, a_max)")

    @property
    def move_duration(self) -> float:
        return self.profile.duration

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """``(y_d, dy_d, ddy_d)`` at time ``t``."""
        rel = t - self.t_first
        if rel < 0.0:
            return self.y_low, 0.0, 0.0
        k = math.floor(rel / self.half_period)
        tau = rel - k * self.half_period
        # floor of a rounded quotient can land one period off at a transition start
        if tau < 0.0:
            k -= 1
            tau += self.half_period
        elif tau >= self.half_period:
            k += 1
            tau -= self.half_period
        start, sign, end = self._moves[k % 2]
        s, ds, dds = self.profile.at(tau)
        if s == self.profile.D:  # land exactly on the level, not on start + D
            return end, 0.0, 0.0
        return start + sign * s, sign * ds, sign * dds
