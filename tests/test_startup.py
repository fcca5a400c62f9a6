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
