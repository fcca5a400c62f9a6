"""The Trajectory FMU alone (docs/design.md section 8): levels, limits, consistency, the paper's timing."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import fmu_file
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_driver import FmuDriver, init_refused_log

H = 1e-3
DEG = math.pi / 180


@pytest.fixture(scope="module")
def path():
    return fmu_file("Trajectory")


def record(driver, path, t_end, h=H, **params):
    """``t, y_d, dy_d, ddy_d`` on the grid ``k h``, including t = 0 (from setup)."""
    d = driver(path, **params)
    n = round(t_end / h)
    out = np.zeros((n + 1, 3))
    out[0] = d.get("y_d", "dy_d", "ddy_d")
    for k in range(n):
        d.t = k * h  # communication points k*h, never accumulated
        d.step(h)
        out[k + 1] = d.get("y_d", "dy_d", "ddy_d")
    return np.arange(n + 1) * h, out[:, 0], out[:, 1], out[:, 2]


@pytest.fixture(scope="module")
def paper_wave(path):
    d = FmuDriver(path, "paper")
    d.initialize()
    try:
        n = 12000
        out = np.zeros((n + 1, 3))
        out[0] = d.get("y_d", "dy_d", "ddy_d")
        for k in range(n):
            d.t = k * H
            d.step(H)
            out[k + 1] = d.get("y_d", "dy_d", "ddy_d")
        return np.arange(n + 1) * H, out[:, 0], out[:, 1], out[:, 2]
    finally:
        d.close()


def test_validates_with_zero_problems_and_units_on_every_real(path):
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit, v.name
    names = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {"y_d", "dy_d", "ddy_d"} <= names


def test_levels_of_the_paper_wave(paper_wave):
    t, y, dy, ddy = paper_wave
    assert np.all(y[t <= 1.0] == 0.0)
    for a, b, level in ((1.9, 3.0, -40 * DEG), (3.9, 5.0, 0.0), (5.9, 7.0, -40 * DEG), (7.9, 9.0, 0.0)):
        m = (t >= a) & (t < b - H / 2)  # at b itself the next move starts (t_k + h is b + 1 ulp)
        assert np.all(y[m] == pytest.approx(level, abs=1e-15))
        assert np.all(dy[m] == 0.0) and np.all(ddy[m] == 0.0)
    assert y.min() >= -40 * DEG - 1e-15 and y.max() <= 1e-15


def test_limits_are_never_exceeded_and_are_reached(paper_wave):
    _, _, dy, ddy = paper_wave
    assert np.abs(dy).max() <= 80 * DEG * (1 + 1e-12)
    assert np.abs(ddy).max() <= 240 * DEG * (1 + 1e-12)
    assert np.abs(dy).max() == pytest.approx(80 * DEG, rel=1e-12)
    assert np.abs(ddy).max() == pytest.approx(240 * DEG, rel=1e-12)


def test_outputs_are_consistent_derivatives(paper_wave):
    """Within each move, trapezoidal integration of ddy_d from the move's start gives dy_d, and
    of dy_d gives y_d, to the rule's accuracy: exact on the polynomial pieces, at most a h/2 in
    speed per acceleration jump (4 per move) and a h^2/8 in position per kink of dy_d."""
    _, y, dy, ddy = paper_wave
    a = 240 * DEG
    for start in (1.0, 3.0, 5.0, 7.0, 9.0, 11.0):
        i0 = round(start / H) - 1
        i1 = i0 + 900
        v_int = dy[i0] + np.concatenate([[0.0], np.cumsum(0.5 * H * (ddy[i0 + 1:i1] + ddy[i0:i1 - 1]))])
        y_int = y[i0] + np.concatenate([[0.0], np.cumsum(0.5 * H * (dy[i0 + 1:i1] + dy[i0:i1 - 1]))])
        assert np.abs(v_int - dy[i0:i1]).max() <= 2 * a * H
        assert np.abs(y_int - y[i0:i1]).max() <= 0.5 * a * H * H
        # the position integral ends 40 deg away, where y_d is at rest
        assert abs(abs(y_int[-1] - y[i0]) - 40 * DEG) < 0.5 * a * H * H and dy[i1 - 1] == 0.0
    # and the other way round: central differences of y_d are dy_d to O(a h)
    assert np.abs(np.gradient(y, H) - dy).max() < a * H


def test_timing_of_the_paper_wave(paper_wave):
    t, y, dy, _ = paper_wave
    moving = dy != 0.0
    starts = t[1:][moving[1:] & ~moving[:-1]] - H  # last still sample, i.e. the start to within h
    assert starts == pytest.approx([1.0, 3.0, 5.0, 7.0, 9.0, 11.0], abs=1.01 * H)
    # first move goes from y_low = 0 down to y_high = -40 deg; each takes 0.833 s
    assert dy[(t > 1.0) & (t < 1.8)].max() < 0
    assert dy[(t > 3.0) & (t < 3.8)].min() > 0
    ends = t[:-1][moving[:-1] & ~moving[1:]] + H
    assert np.array(ends) - np.array(starts) == pytest.approx(0.8333, abs=2 * H)
    # docs/design.md section 8: the arm passes -25 deg at about 5.48 s and -15 deg at about 9.35 s
    t25 = t[(t > 5) & (y <= -25 * DEG)][0]
    t15 = t[(t > 9) & (y <= -15 * DEG)][0]
    # analytic: accelerate 1/3 s to -13.33 deg, then coast at 80 deg/s
    assert t25 == pytest.approx(5 + 1 / 3 + (25 - 40 / 3) / 80, abs=H)
    assert t15 == pytest.approx(9 + 1 / 3 + (15 - 40 / 3) / 80, abs=H)
    assert t25 == pytest.approx(5.48, abs=0.006) and t15 == pytest.approx(9.35, abs=0.006)


def test_triangular_profile_when_the_move_is_short(driver, path):
    """10 deg at 80 deg/s, 240 deg/s^2: v_max would need 26.7 deg, so the speed peaks at
    sqrt(D a) = 49 deg/s after 0.204 s and the move takes 0.408 s."""
    D = 10 * DEG
    a = 240 * DEG
    t, y, dy, ddy = record(driver, path, 1.0, y_low=0.0, y_high=D, t_first=0.2, half_period=0.6)
    t_a = math.sqrt(D / a)
    assert np.abs(dy).max() == pytest.approx(math.sqrt(D * a), rel=2e-3)
    assert np.abs(dy).max() < 80 * DEG * 0.7
    assert np.all(np.abs(ddy) <= a * (1 + 1e-12))
    # no coasting phase: the acceleration is never 0 while moving
    moving = (t > 0.2 + 1e-9) & (t < 0.2 + 2 * t_a - 1e-9)
    assert np.all(ddy[moving] != 0.0)
    i = np.searchsorted(t, 0.2 + 2 * t_a + H)
    assert y[i] == D and dy[i] == 0.0
    # the second transition goes back to y_low from 0.8 s
    assert dy[(t > 0.8) & (t < 0.9)].max() < 0


def test_outputs_at_the_start_time_come_from_setup(path):
    d = FmuDriver(path, "t0", t0=1.2)
    try:
        d.initialize()
        y, dy, ddy = d.get("y_d", "dy_d", "ddy_d")
        # 0.2 s into the first move: still accelerating
        a = 240 * DEG
        assert y == pytest.approx(-0.5 * a * 0.04, rel=1e-12)
        assert dy == pytest.approx(-a * 0.2, rel=1e-12) and ddy == pytest.approx(-a)
    finally:
        d.close()


@pytest.mark.parametrize("name, value", [
    ("v_max", 0.0), ("v_max", -1.0), ("a_max", 0.0), ("half_period", 0.5), ("half_period", 0.0),
    ("t_first", float("nan")),
])
def test_bad_parameters_give_fmi2error_naming_them(path, name, value):
    log = init_refused_log(path, **{name: value})
    assert name in log and repr(value) in log
