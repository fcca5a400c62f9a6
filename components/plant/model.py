"""The flexible-link plant: DC motor, hub friction, N clamped-free assumed
modes and a unilateral spring environment (docs/design.md sections 2, 3 and 10).

State ``x = [theta, q_1..q_N, theta', q_1'..q_N']``.  The equations of motion

    M [theta'', q''] + C [theta', q'] + K [theta, q] = e_0 (kappa_1 u - A_f tanh(lambda_v theta')) + [l, phi_e] f_e

are linear except for the Coulomb friction and the contact force, both scalar
functions of the state acting along fixed directions.  That shapes the
integrator, the exponential (Lawson) RK4 of components/lawson.py (:class:`ExpRK4`
holds one step's matrices): the linear part and the zero-order-hold voltage are
propagated exactly with matrix exponentials (so the stiff higher modes set no
step-size limit and add no error), and the two scalar nonlinearities by the RK4
stages.  Each stage needs only three linear functionals of the state (theta,
tip deflection, theta'), so a step costs one matrix-vector product and a few
dozen float operations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..beam import ModalModel, modal_model
from ..lawson import FRICTION_SLOPES, NO_SLOPE, blocks, held_input_exponential, nearest_slope, substeps
from ..params import Physical
from .noise import Xoshiro256

ENCODER_RESOLUTION = 2 * math.pi / 4096  # SRV02 encoder, 4096 counts per turn

MAX_REFINE = 4  # a step is halved at most this often (1 ms -> 62.5 us)


@dataclass(frozen=True)
class Sensors:
    theta_resolution: float = ENCODER_RESOLUTION  # encoder quantum [rad]; 0 = none
    theta_noise: float = 0.0                      # extra Gaussian noise on theta [rad]
    alpha_noise: float = 2e-4                     # strain-gauge noise on alpha [rad]

    def check(self) -> None:
        for name in ("theta_resolution", "theta_noise", "alpha_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"parameter {name} = {v!r} must be finite and >= 0")


@dataclass(frozen=True)
class PlantDefaults:
    """Defaults of the plant's parameters beyond the physical ones (components/params.py) and
    the sensors' (:class:`Sensors`): the model's and the FMU's start values (fmu.py reads them here)."""

    n_modes: int = 3
    theta_0: float = 0.0
    env_dir: int = -1
    seed: int = 0
    max_substep: float = 1e-3


DEFAULTS = PlantDefaults()
SENSORS = Sensors()  # the sensors' defaults


class LinearPart:
    """Continuous-time matrices of the plant: ``x' = A x + b u + d_f g_f + d_c f_e``."""

    def __init__(self, p: Physical, modes: ModalModel, friction_slope: float = 0.0):
        n = modes.n_modes + 1
        M = modes.mass_matrix()
        Minv = np.linalg.inv(M)
        K = np.diag(np.concatenate([[0.0], modes.omega**2]))
        # friction_slope * A_f * lambda_v of the Coulomb term is moved into the
        # linear part (components/lawson.py)
        self.friction_damping = friction_slope * p.A_f * p.lambda_v
        C = np.diag(np.concatenate([[p.kappa_2 + p.b_v + self.friction_damping], 2 * p.xi * modes.omega]))
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Minv @ K
        A[n:, n:] = -Minv @ C
        e0 = np.zeros(n)
        e0[0] = 1.0
        self.n = n
        self.A = A
        self.b = np.concatenate([np.zeros(n), Minv @ e0 * p.kappa_1])
        self.d_fric = np.concatenate([np.zeros(n), Minv @ e0])  # times the friction remainder
        self.d_contact = np.concatenate([np.zeros(n), Minv @ np.concatenate([[p.l], modes.phi_e])])
        # functionals: theta, z = sum(phi_e q)/l (tan of the tip deflection), theta'
        L = np.zeros((3, 2 * n))
        L[0, 0] = 1.0
        L[1, 1:n] = modes.phi_e / p.l
        L[2, n] = 1.0
        self.L = L


class ExpRK4:
    """One step of length ``h`` of the exponential (Lawson) RK4 scheme."""

    def __init__(self, lin: LinearPart, h: float):
        # exact propagators of the linear part and of the held voltage over h and h/2
        E, G = blocks(held_input_exponential(lin.A, lin.b, h))
        E2, G2 = blocks(held_input_exponential(lin.A, lin.b, h / 2))
        d1, d2 = lin.d_fric, lin.d_contact
        self.h = h
        # the step's factors of the stages and of the final weights, made once per step size
        self.hh = 0.5 * h
        self.w = h / 6.0
        self.w23 = 2 * self.w  # stages 2 and 3 weigh twice
        # x_new = P @ [x, u, c1..c6] with c the stage-weighted nonlinear terms
        self.P = np.column_stack([E, G, E @ d1, E @ d2, E2 @ d1, E2 @ d2, d1, d2])
        L = lin.L
        # Stage values need only theta, z and theta' (the rows of L): of x
        # itself, of E(h/2) x and of E(h) x -- one 9-row product per step.
        self.M9 = np.vstack([L, L @ E2, L @ E])
        self.G2 = tuple((L @ G2).tolist())
        self.G = tuple((L @ G).tolist())
        self.E2d1 = tuple((L @ (E2 @ d1)).tolist())
        self.E2d2 = tuple((L @ (E2 @ d2)).tolist())
        self.d1 = tuple((L @ d1).tolist())
        self.d2 = tuple((L @ d2).tolist())


class PlantModel:
    """The plant as a plain object: parameters in, ``step`` advances, outputs read off."""

    def __init__(self, p: Physical, n_modes: int = DEFAULTS.n_modes, theta_0: float = DEFAULTS.theta_0,
                 env_dir: int = DEFAULTS.env_dir, seed: int = DEFAULTS.seed, sensors: Sensors = SENSORS,
                 max_substep: float = DEFAULTS.max_substep):
        p.check()
        sensors.check()
        if not (isinstance(n_modes, (int, np.integer)) and 1 <= n_modes <= 5):
            raise ValueError(f"parameter n_modes = {n_modes!r} must be an integer in 1..5")
        if env_dir not in (-1, 1):
            raise ValueError(f"parameter env_dir = {env_dir!r} must be -1 (wall below) or +1 (wall above)")
        if not (math.isfinite(theta_0)):
            raise ValueError(f"parameter theta_0 = {theta_0!r} is not finite")
        if not (max_substep > 0 and math.isfinite(max_substep)):
            raise ValueError(f"parameter max_substep = {max_substep!r} must be > 0")
        self.p = p
        self.modes = modal_model(p, int(n_modes))
        self.lins = [LinearPart(p, self.modes, c) for c in FRICTION_SLOPES]
        self.lin = self.lins[-1]
        self.env_dir = int(env_dir)
        self._lambda_v = p.lambda_v
        self._neg_A_f = -p.A_f  # the friction's -A_f tanh(lambda_v theta'), negated once
        self._has_friction = p.A_f > 0
        self.sensors = sensors
        self.max_substep = max_substep
        self._schemes: dict[tuple[float, int], ExpRK4] = {}
        self._substeps: dict[float, int] = {}  # substeps(h, max_substep) per step size
        self.x = np.zeros(2 * self.lin.n)
        self._buf = np.zeros(2 * self.lin.n + 7)  # [x, u, stage terms] for the final product
        # z and z' (tip_z) and energy()'s modal strain term as dot products with the whole state
        # and zero-padded coefficients: the other entries of a finite x meet zeros, whose products
        # add nothing (a + 0 is a but for a = -0, which these sums reach only by underflow), and
        # OpenBLAS's ddot, on at most 12 entries, sums the same products in the same order as
        # on the slices (bit for bit on 300 000 random states for 1 to 5 modes; tests/test_plant.py),
        # without a slice per call (1.3k instructions each). The mass term keeps its slice: a
        # padded matrix goes another way through gemv and changes last bits (1 % of random states).
        n = self.lin.n
        self._tip_of_q = np.zeros(2 * n)
        self._tip_of_q[1:n] = self.modes.phi_e / p.l
        self._tip_of_v = np.zeros(2 * n)
        self._tip_of_v[n + 1:] = self.modes.phi_e / p.l
        self._z_of = None  # the state vector self._z was computed from
        self._z = (0.0, 0.0)
        self._mass = self.modes.mass_matrix()
        self._half_omega2 = np.zeros(2 * n)  # energy()'s (0.5 omega^2) @ q^2, padded (above)
        self._half_omega2[1:n] = 0.5 * self.modes.omega**2
        # energy()'s 0.5 v as a product with an array of halves: the same products, without
        # the Python scalar's conversion (a quarter of that ufunc call's instructions)
        self._halves = np.full(self.lin.n, 0.5)
        self.x[0] = theta_0
        # a generator the native plant reproduces bit for bit (see noise.py)
        self.rng = Xoshiro256(int(seed))
        self.u_applied = 0.0
        self.K_e = 0.0
        self.y_e = 0.0
        self.theta_meas = 0.0
        self.alpha_meas = 0.0
        self.measure()

    # -- environment and friction ------------------------------------------------
    def contact_force(self, y: float) -> float:
        """Unilateral spring: pushes the tip out of the wall, never pulls."""
        pen = self.env_dir * (y - self.y_e)
        if pen <= 0.0 or self.K_e == 0.0:
            return 0.0
        return -self.env_dir * self.K_e * self.p.l * pen

    def _g(self, theta: float, z: float, dtheta: float, damping: float = 0.0) -> tuple[float, float]:
        fric = -self.p.A_f * math.tanh(self.p.lambda_v * dtheta) + damping * dtheta
        return fric, self.contact_force(theta + math.atan(z))

    # -- stepping ------------------------------------------------------------------
    def _scheme(self, h: float, i: int) -> ExpRK4:
        key = (h, i)
        s = self._schemes.get(key)
        if s is None:
            s = self._schemes[key] = ExpRK4(self.lins[i], h)
        return s

    def _slope_index(self, dtheta: float) -> int:
        """Index of the friction slope closest to the local slope sech^2(lambda_v theta')."""
        a = self._lambda_v * dtheta
        if a > 20.0 or a < -20.0:
            return NO_SLOPE
        return nearest_slope(-1.0 / math.cosh(a) ** 2) if self._has_friction else NO_SLOPE

    def step(self, h: float, u: float, K_e: float = 0.0, y_e: float = 0.0) -> None:
        """Advance by ``h`` with voltage request ``u`` held constant and the
        environment ``(K_e, y_e)`` held constant."""
        if K_e < 0:
            raise ValueError(f"input env_K_e = {K_e!r} must be >= 0 (0 means no environment)")
        umax = self.p.u_max
        self.u_applied = umax if u > umax else (-umax if u < -umax else float(u))
        self.K_e, self.y_e = float(K_e), float(y_e)
        n_sub = self._substeps.get(h)
        if n_sub is None:
            if len(self._substeps) > 16:  # a master with a wildly varying step must not grow this forever
                self._substeps.clear()
            n_sub = self._substeps[h] = substeps(h, self.max_substep)
        for _ in range(n_sub):
            self.x = self._advance(self.x, h / n_sub, 0)
        self.measure()

    def _advance(self, x: np.ndarray, h: float, depth: int) -> np.ndarray:
        """One step, halved recursively while the friction slope changes
        within it: the tanh switches over ~1/lambda_v rad/s, often in less
        than a step, and a fixed step through that loses the scheme's order."""
        slope = self._slope_index
        i = slope(x.item(self.lin.n))
        s = self._schemes.get((h, i)) or self._scheme(h, i)
        x_new, (v2, w2, r2) = self._substep(s, self.lins[i].friction_damping, x, self.u_applied)
        # the three stage speeds in turn, as any() over them would (no generator: a third of the cost)
        if depth < MAX_REFINE and (slope(v2) != i or slope(w2) != i or slope(r2) != i):
            x_mid = self._advance(x, h / 2, depth + 1)
            return self._advance(x_mid, h / 2, depth + 1)
        return x_new

    def _substep(self, s: ExpRK4, damping: float, x: np.ndarray, u: float):
        """One Lawson-RK4 step; the stages run on plain floats (three
        functionals each), only the final combination touches the full state."""
        h, hh, w, w23 = s.h, s.hh, s.w, s.w23
        neg_A_f, lam = self._neg_A_f, self._lambda_v
        tanh, atan, contact = math.tanh, math.atan, self.contact_force
        # ndarray.dot: the BLAS call of @ and np.dot, with the least call overhead
        th, z, dth, p0, p1, p2, q0, q1, q2 = s.M9.dot(x).tolist()
        # without an environment every contact force is 0.0: no atan to evaluate
        free = self.K_e == 0.0
        G2, G, a1, a2, d1, d2 = s.G2, s.G, s.E2d1, s.E2d2, s.d1, s.d2
        # functionals of E(h/2) x + G(h/2) u and of E(h) x + G(h) u
        p0 += G2[0] * u
        p1 += G2[1] * u
        p2 += G2[2] * u
        q0 += G[0] * u
        q1 += G[1] * u
        q2 += G[2] * u
        f1 = neg_A_f * tanh(lam * dth) + damping * dth
        c1 = 0.0 if free else contact(th + atan(z))
        v0, v1, v2 = p0 + hh * (f1 * a1[0] + c1 * a2[0]), p1 + hh * (f1 * a1[1] + c1 * a2[1]), p2 + hh * (f1 * a1[2] + c1 * a2[2])
        f2 = neg_A_f * tanh(lam * v2) + damping * v2
        c2 = 0.0 if free else contact(v0 + atan(v1))
        w0, w1, w2 = p0 + hh * (f2 * d1[0] + c2 * d2[0]), p1 + hh * (f2 * d1[1] + c2 * d2[1]), p2 + hh * (f2 * d1[2] + c2 * d2[2])
        f3 = neg_A_f * tanh(lam * w2) + damping * w2
        c3 = 0.0 if free else contact(w0 + atan(w1))
        r0, r1, r2 = q0 + h * (f3 * a1[0] + c3 * a2[0]), q1 + h * (f3 * a1[1] + c3 * a2[1]), q2 + h * (f3 * a1[2] + c3 * a2[2])
        f4 = neg_A_f * tanh(lam * r2) + damping * r2
        c4 = 0.0 if free else contact(r0 + atan(r1))
        buf = self._buf
        buf[:-7] = x
        buf[-7:] = (u, w * f1, w * c1, w23 * (f2 + f3), w23 * (c2 + c3), w * f4, w * c4)
        return s.P.dot(buf), (v2, w2, r2)

    # -- outputs ---------------------------------------------------------------------
    @property
    def theta(self) -> float:
        return self.x.item(0)

    @property
    def dtheta(self) -> float:
        return self.x.item(self.lin.n)

    def tip_z(self) -> tuple[float, float]:
        """``z = sum(phi_e q)/l`` and its rate, cached per state vector: the
        outputs ask for them several times after every step."""
        x = self.x
        if self._z_of is not x:
            self._z = (float(self._tip_of_q.dot(x)), float(self._tip_of_v.dot(x)))
            self._z_of = x
        return self._z

    @property
    def alpha(self) -> float:
        return math.atan(self.tip_z()[0])

    @property
    def dalpha(self) -> float:
        z, dz = self.tip_z()
        return dz / (1.0 + z * z)

    @property
    def y(self) -> float:
        return self.theta + self.alpha

    @property
    def f_e(self) -> float:
        return self.contact_force(self.y)

    def outputs(self) -> tuple[float, float, float, float, float, float]:
        """``(theta, dtheta, alpha, dalpha, y, f_e)`` in one pass: what the properties of the
        same names give, for a facade that publishes them all after every step."""
        x = self.x
        theta = x.item(0)
        z, dz = self.tip_z()
        alpha = math.atan(z)
        y = theta + alpha
        f_e = 0.0 if self.K_e == 0.0 else self.contact_force(y)  # its value without an environment, uncalled
        return theta, x.item(self.lin.n), alpha, dz / (1.0 + z * z), y, f_e

    def energy(self) -> float:
        """Mechanical energy: kinetic of hub and link plus modal strain energy [J]."""
        x = self.x
        v = x[self.lin.n:]
        # ndarray.dot: the BLAS calls of @, with less call overhead
        return float((self._halves * v).dot(self._mass).dot(v) + self._half_omega2.dot(x * x))

    def measure(self) -> None:
        s = self.sensors
        th = self.x.item(0)  # theta and (below) alpha without their properties' calls
        if s.theta_noise > 0:
            th += s.theta_noise * self.rng.standard_normal()
        if s.theta_resolution > 0:
            th = s.theta_resolution * round(th / s.theta_resolution)
        al = math.atan(self.tip_z()[0])
        if s.alpha_noise > 0:
            al += s.alpha_noise * self.rng.standard_normal()
        self.theta_meas, self.alpha_meas = th, al

    # -- FMU state -----------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"x": self.x.copy(), "rng": self.rng.state, "u_applied": self.u_applied,
                "K_e": self.K_e, "y_e": self.y_e, "meas": (self.theta_meas, self.alpha_meas)}

    def set_state(self, st: dict) -> None:
        self.x = np.array(st["x"], dtype=float)
        self.rng.state = tuple(st["rng"])
        self.u_applied, self.K_e, self.y_e = st["u_applied"], st["K_e"], st["y_e"]
        self.theta_meas, self.alpha_meas = st["meas"]

    # -- reference dynamics for tests and cross-checks -----------------------------------
    def rhs(self, x: np.ndarray, u_applied: float) -> np.ndarray:
        """``x'`` of the full nonlinear model (for scipy reference integration)."""
        lin = self.lin
        L = lin.L
        th, z, dth = L @ x
        fric, fe = self._g(th, z, dth)
        return lin.A @ x + lin.b * u_applied + lin.d_fric * fric + lin.d_contact * fe
