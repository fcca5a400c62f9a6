"""filterpy's ExtendedKalmanFilter, imported without scipy.stats and scipy.ndimage.

filterpy's package ``__init__`` files import every filter of the library and
``filterpy.stats``, which imports scipy.stats; ``filterpy.discrete_bayes``
imports scipy.ndimage.  Together that is about 0.4 s, more than the rest of an
FMU's start-up.  The EKF module itself needs only ``filterpy.common`` and, for
its log-likelihood properties (which the observer never reads), ``logpdf``.

So, unless filterpy is imported already, ``filterpy/kalman/EKF.py`` is loaded
under its own name with two empty parent packages in ``sys.modules`` (their
directories as ``__path__``, their ``__init__`` not run) and a
``filterpy.stats`` whose ``logpdf`` imports the real one on its first call.
The three stand-ins are removed right after: a later ``import filterpy``
anywhere in the process runs the real, complete package, which then reuses
this EKF module (one ExtendedKalmanFilter class per process).
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from pathlib import Path


def _logpdf(*args, **kwargs):
    from filterpy.stats import logpdf  # the real package, on first use

    return logpdf(*args, **kwargs)


def extended_kalman_filter() -> type:
    kalman = sys.modules.get("filterpy.kalman")
    if kalman is not None and hasattr(kalman, "ExtendedKalmanFilter"):
        return kalman.ExtendedKalmanFilter
    loaded = sys.modules.get("filterpy.kalman.EKF")
    if loaded is not None:
        return loaded.ExtendedKalmanFilter
    spec = importlib.util.find_spec("filterpy")  # a top-level spec: nothing is executed
    if spec is None or spec.origin is None:
        raise ImportError("filterpy is not installed")
    base = Path(spec.origin).parent
    stand_ins = {}
    for name, path in (("filterpy", base), ("filterpy.kalman", base / "kalman")):
        m = types.ModuleType(name)
        m.__path__ = [str(path)]
        stand_ins[name] = m
    stats = types.ModuleType("filterpy.stats")
    stats.logpdf = _logpdf
    stand_ins["filterpy.stats"] = stats
    added = [n for n in stand_ins if n not in sys.modules]
    sys.modules.update({n: stand_ins[n] for n in added})
    try:
        return importlib.import_module("filterpy.kalman.EKF").ExtendedKalmanFilter
    finally:
        for n in added:
            if sys.modules.get(n) is stand_ins[n]:
                del sys.modules[n]
