"""FMU facade of the flexible-link plant: variables in, PlantModel, variables out."""
from __future__ import annotations

from ..fmi.base import SlfmSlave, inp, out, param, physical_params
from ..params import Physical
from .model import DEFAULTS, SENSORS, PlantModel, Sensors


class FlexibleLinkPlant(SlfmSlave):
    model_description = ("Single-link flexible manipulator on a DC motor: N clamped-free assumed modes, "
                         "hub friction, voltage saturation, unilateral spring environment, noisy sensors")
    variables = [
        *physical_params(),
        param("n_modes", DEFAULTS.n_modes, None, "number of assumed modes of the link (1..5)", type=int),
        param("theta_0", DEFAULTS.theta_0, "rad", "initial hub angle"),
        param("env_dir", DEFAULTS.env_dir, None, "side of the wall: -1 below y_e (the paper's case), +1 above", type=int),
        param("seed", DEFAULTS.seed, None, "seed of the sensor-noise generator", type=int),
        param("theta_resolution", SENSORS.theta_resolution, "rad", "encoder quantum of theta_meas (0: none)"),
        param("theta_noise", SENSORS.theta_noise, "rad", "standard deviation of Gaussian noise on theta_meas"),
        param("alpha_noise", SENSORS.alpha_noise, "rad", "standard deviation of Gaussian noise on alpha_meas"),
        param("max_substep", DEFAULTS.max_substep, "s", "longest internal integration step"),
        inp("u", 0.0, "V", "motor voltage request (saturated at u_max)"),
        inp("env_K_e", 0.0, "N/m", "environment stiffness (0: no environment)"),
        inp("env_y_e", 0.0, "rad", "environment rest position as a tip angle"),
        out("theta", "rad", "hub angle"),
        out("dtheta", "rad/s", "hub angular velocity"),
        out("alpha", "rad", "tip deflection angle atan(w(l)/l)"),
        out("dalpha", "rad/s", "rate of the tip deflection angle"),
        out("y", "rad", "tip angle theta + alpha"),
        out("f_e", "N", "true contact force on the tip, positive toward increasing y"),
        out("theta_meas", "rad", "encoder reading of theta (quantised, noisy)"),
        out("alpha_meas", "rad", "strain-gauge reading of alpha (noisy)"),
        out("u_applied", "V", "motor voltage after saturation"),
        out("energy", "J", "mechanical energy of hub and link"),
    ]

    def setup(self) -> None:
        phys = Physical.from_object(self)
        self.model = PlantModel(
            phys, n_modes=self.n_modes, theta_0=self.theta_0, env_dir=self.env_dir, seed=self.seed,
            sensors=Sensors(self.theta_resolution, self.theta_noise, self.alpha_noise),
            max_substep=self.max_substep)
        self._publish()

    def step(self, t: float, h: float) -> None:
        self.model.step(h, self.u, self.env_K_e, self.env_y_e)
        self._publish()

    def _publish(self) -> None:
        m = self.model
        self.theta, self.dtheta, self.alpha, self.dalpha, self.y, self.f_e = m.outputs()
        self.theta_meas, self.alpha_meas = m.theta_meas, m.alpha_meas
        self.u_applied = m.u_applied
        self.energy = m.energy()
