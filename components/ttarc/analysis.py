"""The TTARC's loop linearised about rest, sampled at the communication step
(docs/settling.md): why the old design's vibration feedback adds no damping and
the new one does.  Plain numpy, no FMI."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..beam import modal_model
from ..linalg import expm_taylor
from ..params import Physical
from ..plant.model import LinearPart
from .model import Gains, TTARCModel

# the estimate errors the sampled loop takes as inputs, in this order
NOISE_CHANNELS = ("theta", "dtheta", "alpha", "dalpha")


@dataclass
class SampledLoop:
    """``x_{k+1} = Phi x_k + B n_k``, ``u_k = K x_k + D n_k``, hub rate ``C x_k``: the
    loop over one step, n the estimate errors of NOISE_CHANNELS.  States: the plant's,
    then s_f (old design) or z, v (new design), then the offset estimate d^."""
    Phi: np.ndarray
    B: np.ndarray
    K: np.ndarray
    D: np.ndarray
    C: np.ndarray
    h: float

    def response(self, freq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frequency responses [f, channel] from the estimate errors to u and to the
        hub rate theta', at ``freq`` [Hz]."""
        eye = np.eye(self.Phi.shape[0])
        tu = np.empty((len(freq), self.B.shape[1]), complex)
        tv = np.empty_like(tu)
        for i, f in enumerate(freq):
            x = np.linalg.solve(np.exp(2j * math.pi * f * self.h) * eye - self.Phi, self.B)
            tu[i], tv[i] = self.K @ x + self.D, self.C @ x
        return tu, tv


def sampled_loop(g: Gains, plant: Physical, ctrl: Physical = Physical(), n_modes: int = 3, h: float = 1e-3,
                 friction_slope: float = 0.0, compensation_slope: float = 0.0,
                 offset_rate: float = 0.0) -> SampledLoop:
    """The N-mode plant under the law held over each step of length h, linearised
    about rest: estimates frozen at nominal except, with ``offset_rate`` (gamma_d),
    the offset d^ (its law d^' = gamma_d s is linear), u_s inside its boundary layer.
    ``friction_slope``: 0 the plant's Coulomb term saturated and cancelled by the
    compensation (the hub sliding), 1 the plant's tanh friction in its linear range,
    the damper ``A_f lambda_v``.  ``compensation_slope`` = 1 adds the compensation's
    own linear range, ``-c_fric lambda_v theta^'/K_u``; with friction_slope 1 the two
    cancel on the true hub rate and leave the compensation acting on the estimate's
    error (the default design at rest), with friction_slope 0 it is the compensation
    on the reference velocity (0 at rest, nothing added)."""
    modes = modal_model(plant, n_modes)
    lin = LinearPart(plant, modes, friction_slope)
    c = TTARCModel(ctrl, g)
    n, m = lin.n, 2 * lin.n
    nx = m + 3
    pe = modes.phi_e / plant.l
    x = {k: np.zeros(nx + len(NOISE_CHANNELS)) for k in ("th", "al", "dth", "dal", "z", "v", "d")}
    x["th"][0], x["dth"][n] = 1.0, 1.0
    x["al"][1:n], x["dal"][n + 1:m] = pe, pe
    x["z"][m], x["v"][m + 1], x["d"][m + 2] = 1.0, 1.0, 1.0
    plant_rate = x["dth"][:nx].copy()
    for i, k in enumerate(("th", "dth", "al", "dal")):
        x[k][nx + i] = 1.0   # the estimate = the state + its error
    k = c.nominal
    k_s = g.k_r + g.h_s / g.eps
    kf1, kf2, _ = c.fast_gains()
    fast = g.fast_on * (g.mu_f > 0)
    w = -g.p_w
    if g.fast_in_reference:
        cc = g.mu_f * kf2 * fast
        q = cc * x["al"]                       # at rest y_r'' = 0, so eta = alpha
        dz = x["v"] - q
        ddz = -2 * w * x["v"] + 2 * w * q - w * w * x["z"] - cc * x["dal"]
        e, de = x["th"] + g.Gamma * x["al"] - x["z"], x["dth"] + g.Gamma * x["dal"] - dz
        u_f = np.zeros_like(q)
    else:
        ddz = np.zeros_like(x["th"])
        e, de = x["th"] + g.Gamma * x["al"], x["dth"] + g.Gamma * x["dal"]
        u_f = -g.mu_f * fast * (kf1 * x["al"] + kf2 * x["dal"])
    s = de + g.k1 * e
    fric = compensation_slope * ctrl.lambda_v * x["dth"]
    K = (-(k[1] * x["al"] + k[2] * x["dth"] + k[3] * x["dal"] + k[4] * fric + x["d"]) + ddz - g.k1 * de - k_s * s
         + u_f) / k[0]
    aug = np.zeros((m + 1, m + 1))
    aug[:m, :m], aug[:m, m] = lin.A, lin.b
    F = expm_taylor(aug * h)
    Phi = np.zeros((nx, nx + len(NOISE_CHANNELS)))
    Phi[:m, :m] = F[:m, :m]
    Phi[:m] += np.outer(F[:m, m], K)
    if g.fast_in_reference:
        # the exact update of (z, v) with q held, as TTARCModel._advance_reference
        E, wh = math.exp(-w * h), w * h
        g1 = (1 - E * (1 + wh)) / w**2
        i1 = (1 - E) / w + w * g1
        Phi[m] = E * ((1 + wh) * x["z"] + h * x["v"]) + (-i1 + 2 * w * g1) * q
        Phi[m + 1] = E * (-w * wh * x["z"] + (1 - wh) * x["v"]) + (w * w * g1 + 2 * w * h * E) * q
        s_adapt = s
    else:
        decay = math.exp(-k_s * h)
        Phi[m] = (1 - decay) / k_s * u_f
        Phi[m, m] += decay
        Phi[m + 1, m + 1] = 1.0  # unused state, a pole at z = 1 that is dropped below
        s_adapt = s - x["z"] * g.adapt_ignore_fast   # x["z"] is s_f's slot here
    Phi[m + 2] = x["d"] + h * offset_rate * g.adapt_on * s_adapt
    return SampledLoop(Phi[:, :nx], Phi[:, nx:], K[:nx], K[nx:], plant_rate, h)


def sampled_loop_poles(g: Gains, plant: Physical, ctrl: Physical = Physical(), n_modes: int = 3,
                       h: float = 1e-3, friction_slope: float = 0.0) -> np.ndarray:
    """Poles (log z / h, 1/s) of :func:`sampled_loop` with ideal state sensing and the
    offset frozen: with ``friction_slope = 0`` the friction compensation cancels the
    plant's Coulomb term (the hub sliding); with 1, the compensation on the reference
    velocity at rest, the plant's tanh friction acts as the damper ``A_f lambda_v`` it
    is near zero speed.  States: the plant's, then s_f (old design) or the reference
    correction z, v (new design)."""
    loop = sampled_loop(g, plant, ctrl, n_modes, h, friction_slope)
    z = np.linalg.eigvals(loop.Phi[:-1, :-1])   # the frozen offset: a pole at z = 1
    if not g.fast_in_reference:
        z = np.delete(z, np.argmin(np.abs(z - 1.0)))
    return np.log(z.astype(complex)) / h


def friction_describing_function(amplitude: float, omega: float, p: Physical = Physical(), h: float = 1e-3,
                                 compensated: bool = True, samples: int = 64) -> complex:
    """First harmonic of the net Coulomb torque on the hub over the velocity, for a hub
    velocity ``amplitude sin(omega t)`` [rad/s]: the plant's ``-A_f tanh(lambda_v theta')``
    plus, if ``compensated``, the controller's ``+A_f tanh(lambda_v theta'(t_k))`` held
    over each step of length h (the old design with exact velocities).  Its real part
    is an equivalent viscous damping [N m s/rad]: positive takes energy out of the
    oscillation, negative would feed a limit cycle.  Averaged over ``samples`` phases
    of the sampling instants against the oscillation."""
    period = 2.0 * math.pi / omega
    n = max(2000, int(round(period / h)) * 200)
    t = np.arange(n) * (period / n)
    v = amplitude * np.sin(omega * t)
    acc = 0j
    for j in range(samples):
        torque = -p.A_f * np.tanh(p.lambda_v * v)
        if compensated:
            t_k = np.floor((t - j * h / samples) / h) * h + j * h / samples  # last sampling instant
            torque = torque + p.A_f * np.tanh(p.lambda_v * amplitude * np.sin(omega * t_k))
        # first harmonic against the velocity's phasor; N = -F1/V1 so that N > 0 damps
        acc += -2.0 * np.mean(torque * np.exp(-1j * omega * t)) / (-1j * amplitude)
    return acc / samples
