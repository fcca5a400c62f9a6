"""Start-up cost: what the Python FMUs import (components/observer/filterpy_ekf.py)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_the_observer_imports_filterpys_ekf_without_scipy_stats_and_filterpy_stays_whole():
    out = _python(
        "import sys\n"
        "from components.observer.model import ExtendedKalmanFilter, ObserverModel\n"
        "from components.params import Physical\n"
        "m = ObserverModel(Physical())\n"
        "print(sorted(n for n in sys.modules if n.startswith(('scipy.stats', 'scipy.ndimage'))))\n"
        "print(sorted(n for n in ('filterpy', 'filterpy.kalman', 'filterpy.stats') if n in sys.modules))\n"
        "import filterpy.kalman, filterpy.stats\n"  # a later import: the real, complete package
        "print(filterpy.kalman.ExtendedKalmanFilter is ExtendedKalmanFilter, isinstance(m.ekf, ExtendedKalmanFilter),"
        " hasattr(filterpy.stats, 'multivariate_gaussian'))\n"
        "from components.observer.model import H\n"
        "m.ekf.update(__import__('numpy').zeros((2, 1)), HJacobian=lambda x: H, Hx=lambda x: H @ x)\n"
        "import math; print(math.isfinite(m.ekf.log_likelihood))\n")
    lines = out.splitlines()
    assert lines[0] == "[]", f"scipy.stats or scipy.ndimage imported: {lines[0]}"
    assert lines[1] == "[]", f"stand-in modules left behind: {lines[1]}"
    assert lines[2] == "True True True"
    assert lines[3] == "True", "the EKF's log-likelihood (filterpy.stats.logpdf, imported on use) works"


def test_the_fmus_start_without_scipy_optimize_and_find_the_same_roots():
    out = _python(
        "import sys\n"
        "from components.beam import modal_model\n"
        "from components.params import Physical\n"
        "from components.zeros import gamma_star\n"
        "m = modal_model(Physical(), 3)\n"
        "g = gamma_star(Physical(), 2)\n"
        "print(sorted(n for n in sys.modules if n.startswith(('scipy.optimize', 'scipy.special', 'scipy.fft'))))\n"
        "print(repr(g))\n")
    lines = out.splitlines()
    assert lines[0] == "['scipy.optimize._zeros']", f"imported: {lines[0]}"
    # the same value through the public function, in a process that imports scipy.optimize first
    ref = _python("import scipy.optimize\nfrom components.params import Physical\n"
                  "from components.zeros import gamma_star\nprint(repr(gamma_star(Physical(), 2)))\n")
    assert lines[1] == ref.strip()


def test_brentq_is_scipys_bit_for_bit_and_refuses_as_it_does():
    import math

    import numpy as np
    import pytest
    from scipy.optimize import brentq as public

    from components import beam
    from components.brent import brentq

    rng = np.random.default_rng(7)
    for _ in range(200):
        a, b, c = rng.uniform(-3, 3, 3)
        def f(x, a=a, b=b, c=c):
            return math.sin(a * x + b) - 0.3 * c

        lo, hi = -4.0, 4.0
        grid = np.linspace(lo, hi, 65)
        vals = [f(x) for x in grid]
        i = next((i for i in range(64) if vals[i] * vals[i + 1] < 0), None)
        if i is None:
            continue
        for kw in ({}, {"xtol": 1e-15}, {"xtol": 1e-10, "rtol": 1e-9}):
            assert brentq(f, grid[i], grid[i + 1], **kw) == public(f, grid[i], grid[i + 1], **kw)
    mu = 0.5
    assert brentq(beam._freq_eq_scaled, 1.0, 3.0, args=(mu,), xtol=1e-15) == public(
        beam._freq_eq_scaled, 1.0, 3.0, args=(mu,), xtol=1e-15)
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: math.nan, 0.0, 1.0)
    with pytest.raises(ValueError, match="xtol too small"):
        brentq(math.cos, 1.0, 2.0, xtol=0.0)
    with pytest.raises(ValueError):  # no sign change
        brentq(lambda x: 1.0 + x * x, 0.0, 1.0)


def test_a_private_brentq_of_another_form_is_not_used():
    from components import brent

    assert brent._load_compiled() is not None, "this scipy's _brentq answers as expected"
    # another signature, another return type, a wrong root: each falls back to the public function
    assert not brent._answers(lambda f, a, b: 0.25)
    assert not brent._answers(lambda *args: (0.25, None))
    assert not brent._answers(lambda *args: 0.5)
