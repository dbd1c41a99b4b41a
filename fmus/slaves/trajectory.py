"""``<Robot>Trajectory``: the report's / paper's rest-to-rest quintic reference (report eq 5.70, paper eq 28).

theta_r(t) = theta_r0 + delta f(t / t_f), f = 6 tau^5 - 15 tau^4 + 10 tau^3, held at its end points outside
[0, t_f] (controllers.trajectory.Quintic); start values from the preset's printed table (Table 5.4, 6.6,
6.10 or the paper's Table 2). The outputs after ``do_step(t, h)`` are the reference at t + h.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu import DefaultExperiment

from fmus import runtime as rt
from fmus.fmi import FlexarmSlave
from fmus.catalog import ROBOT_PREFIX, TRAJECTORY_TABLE
from fmus.kinds import declare_quintic, quintic_of
from plant.parameters import robot_info


class QuinticTrajectory(FlexarmSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(rt.robot_of(self))
        nt = info.n_theta
        table = TRAJECTORY_TABLE[info.name]
        self.description = f"{ROBOT_PREFIX[info.name]}Trajectory: quintic reference of table '{table}' for preset {info.name}"
        tu = list(info.theta_units)
        j = [f"joint {k + 1}" for k in range(nt)]
        quintic = declare_quintic(self, info)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=quintic.t_final, step_size=0.01)
        self.add_output("theta_ref", size=nt, unit=tu, initial="calculated",
                        description=[f"reference angle of {x}" for x in j])
        self.add_output("theta_ref_dot", size=nt, unit=info.rate_units(tu), initial="calculated",
                        description=[f"reference speed of {x}" for x in j])
        self.add_output("theta_ref_ddot", size=nt, unit=[u + "/s2" for u in tu], initial="calculated",
                        description=[f"reference acceleration of {x}" for x in j])
        self.add_constant("_quintic", None)  # rebuilt from the parameters at initialization

    def validate_parameters(self):
        self._quintic = quintic_of(self)

    def initialize(self):
        self._publish(self._current_time)

    def step(self, t, h):
        self._publish(t + h)

    def _publish(self, t):
        self.theta_ref[:], self.theta_ref_dot[:], self.theta_ref_ddot[:] = self._quintic.evaluate(t)
