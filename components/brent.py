"""``scipy.optimize.brentq`` without importing scipy.optimize.

The package ``__init__`` of scipy.optimize imports the whole package (linprog,
and through it scipy.fft and scipy.special): about 0.3 s of the start-up of
every process that runs our FMUs, for this one function.  Brent's method itself
is scipy's compiled ``scipy.optimize._zeros`` extension, which needs nothing
from the rest of the package.  It is loaded here from its file, without its
package, and called with the arguments ``scipy.optimize.brentq`` passes it, so
the roots are the same, bit for bit.  Where that cannot be done (another scipy
layout, or a ``_brentq`` that does not answer a known root in the form this module
expects: checked once, when it is loaded), ``scipy.optimize.brentq`` itself is used.
"""
from __future__ import annotations

import importlib.machinery
import importlib.util
import math
import sys
from pathlib import Path

import numpy as np

# scipy.optimize.brentq's defaults
XTOL, RTOL, MAXITER = 2e-12, 4 * np.finfo(float).eps, 100

_UNSET = object()
_compiled = _UNSET


def _load_compiled():
    """scipy's C ``_brentq``, or None."""
    name = "scipy.optimize._zeros"
    mod = sys.modules.get(name)
    if mod is None:
        spec = importlib.util.find_spec("scipy")  # a top-level spec: nothing is executed
        if spec is None or spec.origin is None:
            return None
        folder = Path(spec.origin).parent / "optimize"
        path = next((folder / f"_zeros{s}" for s in importlib.machinery.EXTENSION_SUFFIXES
                     if (folder / f"_zeros{s}").is_file()), None)
        if path is None:
            return None
        loader = importlib.machinery.ExtensionFileLoader(name, str(path))
        mod = importlib.util.module_from_spec(importlib.util.spec_from_file_location(name, path, loader=loader))
        loader.exec_module(mod)
    fn = getattr(mod, "_brentq", None)
    return fn if fn is not None and _answers(fn) else None


def _answers(fn) -> bool:
    """Whether ``fn`` takes scipy.optimize.brentq's arguments and returns a float root: a
    private function may change with scipy's version, and a wrong call must not reach a block."""
    try:
        root = fn(lambda x: x - 0.25, 0.0, 1.0, XTOL, RTOL, MAXITER, (), False, True)
    except Exception:  # noqa: BLE001 - any failure: the public function instead
        return False
    return type(root) is float and root == 0.25


def _finite_or_raise(f):
    def g(x, *args):
        fx = f(x, *args)
        if math.isnan(fx):  # as scipy.optimize.brentq: a NaN ends the search
            raise ValueError(f"The function value at x={x} is NaN; solver cannot continue.")
        return fx

    return g


def brentq(f, a: float, b: float, args: tuple = (), xtol: float = XTOL, rtol: float = RTOL,
           maxiter: int = MAXITER) -> float:
    """A root of ``f`` in ``[a, b]`` (signs differ at the ends): ``scipy.optimize.brentq``'s."""
    global _compiled
    if _compiled is _UNSET:
        try:
            _compiled = _load_compiled()
        except Exception:  # noqa: BLE001 - then the public function does it
            _compiled = None
    if _compiled is None:
        from scipy.optimize import brentq as public

        return public(f, a, b, args=args, xtol=xtol, rtol=rtol, maxiter=maxiter)
    if xtol <= 0:
        raise ValueError(f"xtol too small ({xtol:g} <= 0)")
    if rtol < RTOL:
        raise ValueError(f"rtol too small ({rtol:g} < {RTOL:g})")
    return _compiled(_finite_or_raise(f), a, b, xtol, rtol, int(maxiter), tuple(args), False, True)
