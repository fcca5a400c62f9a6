"""The linearised loop from the estimate errors to the voltage (docs/settling.md, "The
voltage floor at rest"): the state-space model the noise floor is computed with must be
the law itself, step for step, on the same sampled plant."""
from __future__ import annotations

import numpy as np
import pytest

from components.beam import modal_model
from components.linalg import expm_taylor
from components.params import Physical
from components.plant.model import LinearPart
from components.ttarc.analysis import NOISE_CHANNELS, sampled_loop
from components.ttarc.model import Gains, TTARCModel, old_design

GAMMA_D = Gains().rates[-1]


def law_on_linear_plant(g: Gains, friction_slope: float, noise: np.ndarray, x0: np.ndarray, h: float = 1e-3):
    """u of TTARCModel (only d^ adapting) on the sampled linear plant, the estimates
    being the states plus ``noise`` (rows: steps, columns: NOISE_CHANNELS)."""
    p = Physical()
    modes = modal_model(p, 3)
    lin = LinearPart(p, modes, friction_slope)
    n, m = lin.n, 2 * lin.n
    aug = np.zeros((m + 1, m + 1))
    aug[:m, :m], aug[:m, m] = lin.A, lin.b
    F = expm_taylor(aug * h)
    pe = modes.phi_e / p.l
    ctrl = TTARCModel(p, g)
    x = x0.copy()
    u = np.empty(len(noise))
    for k, nk in enumerate(noise):
        th, dth, al, dal = x[0] + nk[0], x[n] + nk[1], pe @ x[1:n] + nk[2], pe @ x[n + 1:m] + nk[3]
        u[k] = ctrl.step(h, 0.0, 0.0, 0.0, th, dth, al, dal, 0.0, ddy_d=0.0).u
        x = F[:m, :m] @ x + F[:m, m] * u[k]
    return u


@pytest.mark.parametrize("design, friction_slope, compensation_slope", [
    ("new", 1.0, 1.0),     # the default at rest: friction and compensation in their linear range
    ("new", 0.0, 0.0),     # the hub sliding: both saturated
    ("old", 1.0, 1.0),
])
def test_sampled_loop_is_the_law_on_the_linear_plant(design, friction_slope, compensation_slope):
    """Small estimate errors (1e-9, so tanh(lambda_v theta') and sat stay linear) through TTARCModel with
    only the offset adapting, and through the linear model: the same u to 1e-6."""
    rates = (0.0,) * 6 + (GAMMA_D,)
    g = Gains(rates=rates) if design == "new" else old_design(rates=rates)
    if compensation_slope == 0.0:
        g = Gains(rates=rates, friction_on_reference=1)   # the compensation on y_r' = 0 at rest
    rng = np.random.default_rng(3)
    steps = 1500
    noise = 1e-9 * rng.standard_normal((steps, len(NOISE_CHANNELS)))
    loop = sampled_loop(g, Physical(), friction_slope=friction_slope, compensation_slope=compensation_slope,
                        offset_rate=GAMMA_D)
    x0 = np.zeros(loop.Phi.shape[0])
    x0[:8] = 1e-9 * rng.standard_normal(8)
    want = law_on_linear_plant(g, friction_slope, noise, x0[:8])
    x, got = x0, np.empty(steps)
    for k in range(steps):
        got[k] = loop.K @ x + loop.D @ noise[k]
        x = loop.Phi @ x + loop.B @ noise[k]
    assert np.max(np.abs(got - want)) <= 1e-6 * np.max(np.abs(want))


def test_offset_adaptation_is_an_integrator_on_s():
    """With gamma_d the offset adds a pole near z = 1 that the frozen loop does not have,
    and the loop stays stable (every pole inside the unit circle)."""
    frozen = sampled_loop(Gains(), Physical(), friction_slope=1.0, compensation_slope=1.0)
    adapting = sampled_loop(Gains(), Physical(), friction_slope=1.0, compensation_slope=1.0, offset_rate=GAMMA_D)
    assert np.max(np.abs(np.linalg.eigvals(adapting.Phi))) < 1.0
    assert np.max(np.abs(np.linalg.eigvals(frozen.Phi))) == pytest.approx(1.0, abs=1e-12)

