"""Trivial blocks with outputs known in closed form, so the orchestrator's
tests can check co-simulation semantics value by value.

Timing convention of every block (that of our base class): outputs are
computed in ``setup()`` (fmi2ExitInitializationMode) and at the end of each
``doStep``, from the inputs held constant over the step.  Setting an input
never changes an output until the next step.
"""
from __future__ import annotations

import math
import os

from ..fmi.base import BlockError, SlfmSlave, Var, inp, out, param


class Gain(SlfmSlave):
    """``y = k*u``, also at initialisation (a direct feedthrough)."""

    model_description = "Static gain y = k*u (orchestrator test block)"
    variables = [
        param("k", 1.0, "1", "gain"),
        inp("u", 0.0, "1", "input"),
        out("y", "1", "k*u"),
    ]

    def setup(self) -> None:
        self.y = self.k * self.u

    def step(self, t: float, h: float) -> None:
        self.y = self.k * self.u

    def get_state(self) -> dict:
        return {}


class Product(Gain):
    """``y = k*u`` with the gain an input: the Gain's interface with ``k``
    changing causality (for the orchestrator's swap checks)."""

    model_description = "Product y = k*u of two inputs (orchestrator test block)"
    variables = [
        inp("k", 1.0, "1", "gain"),
        inp("u", 0.0, "1", "input"),
        out("y", "1", "k*u"),
    ]


class UnitDelay(SlfmSlave):
    """``y(t_{k+1}) = u(t_k)``, ``y(t_0) = y0``: no feedthrough, not even at initialisation."""

    model_description = "Unit delay y(t+h) = u(t) (orchestrator test block)"
    variables = [
        param("y0", 0.0, "1", "output at the start time"),
        inp("u", 0.0, "1", "input"),
        out("y", "1", "the input held during the previous step"),
    ]

    def setup(self) -> None:
        self.y = self.y0

    def step(self, t: float, h: float) -> None:
        self.y = self.u

    def get_state(self) -> dict:
        return {}


class Integrator(SlfmSlave):
    """``y' = u`` integrated exactly for an input held over each step."""

    model_description = "Integrator y' = u (orchestrator test block)"
    variables = [
        param("y0", 0.0, "1", "initial value"),
        param("seed", 0, None, "unused; lets tests check the scenario seed", type=int),
        inp("u", 0.0, "1", "rate"),
        out("y", "1", "integral of u"),
        out("steps", None, "number of steps taken", start=0, type=int),
    ]

    def setup(self) -> None:
        self.y = self.y0
        self.steps = 0

    def step(self, t: float, h: float) -> None:
        self.y = self.y + h * self.u
        self.steps = self.steps + 1

    def get_state(self) -> dict:
        return {}


class FaultInjector(SlfmSlave):
    """``y = u`` until ``t_fail``; from the first step ending at or after
    ``t_fail`` on it fails as ``mode`` says: 1 fmi2Error, 2 y = NaN, 3 y = +inf,
    4 the host process dies (``os._exit``: a foreign FMU that crashes its host,
    for the sweep's lost-worker handling; our own FMUs never do this), 5 a
    KeyboardInterrupt in the block's code (a Ctrl-C that reaches it)."""

    model_description = "Pass-through that fails at a given time (orchestrator test block)"
    variables = [
        param("t_fail", 1.0, "s", "time of the fault"),
        param("mode", 1, None, "0 none, 1 fmi2Error, 2 NaN output, 3 infinite output, 4 kill the host process, "
              "5 KeyboardInterrupt", type=int),
        inp("u", 0.0, "1", "input"),
        Var("flag", "input", 0, None, "an Integer input (for type checks)", type=int),
        out("y", "1", "u, until the fault"),
    ]

    def setup(self) -> None:
        self.y = self.u

    def step(self, t: float, h: float) -> None:
        if self.mode and t + h >= self.t_fail - 1e-12:
            if self.mode == 1:
                raise BlockError(f"injected fault at t = {t + h:.6g} s")
            if self.mode == 4:
                os._exit(70)
            if self.mode == 5:
                raise KeyboardInterrupt
            self.y = math.nan if self.mode == 2 else math.inf
            return
        self.y = self.u

    def get_state(self) -> dict:
        return {}


class VendorGain(SlfmSlave):
    """The Gain as another tool might ship it: other names and degrees,
    ``y_deg = gain * u_deg + bias_deg`` (for the orchestrator's name and
    unit mapping: it replaces a Gain whose contract is in rad)."""

    model_description = "Gain in degrees with vendor names (orchestrator mapping test block)"
    variables = [
        param("gain", 1.0, "1", "gain"),
        param("bias_deg", 0.0, "deg", "offset added to the output"),
        inp("u_deg", 0.0, "deg", "input angle"),
        Var("mode_in", "input", 0, None, "an Integer input (for the mapping's type checks)", type=int),
        out("y_deg", "deg", "gain*u_deg + bias_deg"),
        out("n_steps", None, "number of steps taken", start=0, type=int),
    ]

    def setup(self) -> None:
        self.y_deg = self.gain * self.u_deg + self.bias_deg
        self.n_steps = 0

    def step(self, t: float, h: float) -> None:
        self.y_deg = self.gain * self.u_deg + self.bias_deg
        self.n_steps = self.n_steps + 1

    def get_state(self) -> dict:
        return {}
