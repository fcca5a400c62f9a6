"""FMU facade of the reference trajectory: parameters in, TrajectoryModel, y_d out at t + h."""
from __future__ import annotations

from ..fmi.base import SlfmSlave, out, param
from .model import DEFAULTS, TrajectoryModel


class Trajectory(SlfmSlave):
    model_description = ("Square-wave tip reference between y_low and y_high with trapezoidal-velocity "
                         "transitions limited by v_max and a_max (triangular when too short)")
    variables = [
        param("y_low", DEFAULTS.y_low, "rad", "level before the first transition"),
        param("y_high", DEFAULTS.y_high, "rad", "level reached by the first transition"),
        param("v_max", DEFAULTS.v_max, "rad/s", "speed limit of a transition"),
        param("a_max", DEFAULTS.a_max, "rad/s2", "acceleration limit of a transition"),
        param("t_first", DEFAULTS.t_first, "s", "start time of the first transition"),
        param("half_period", DEFAULTS.half_period, "s", "time between the starts of consecutive transitions"),
        out("y_d", "rad", "desired tip angle"),
        out("dy_d", "rad/s", "desired tip angular velocity"),
        out("ddy_d", "rad/s2", "desired tip angular acceleration"),
        out("move_duration", "s", "duration of one transition"),
    ]

    def setup(self) -> None:
        self.model = TrajectoryModel(self.y_low, self.y_high, self.v_max, self.a_max,
                                     self.t_first, self.half_period)
        self.move_duration = self.model.move_duration
        self._publish(self.experiment_start)  # the outputs at initialisation belong to the start time

    def step(self, t: float, h: float) -> None:
        self._publish(t + h)

    def _publish(self, t: float) -> None:
        self.y_d, self.dy_d, self.ddy_d = self.model.evaluate(t)

    def get_state(self) -> dict:
        return {}  # outputs are a pure function of time and parameters
