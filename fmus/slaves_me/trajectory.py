"""``<Robot>TrajectoryME``: the rest-to-rest quintic reference (report eq 5.70, paper eq 28) as an FMI 3.0 Model
Exchange FMU (the Model Exchange twin of ``<Robot>Trajectory``, fmus/slaves/trajectory.py).

theta_r(t) = theta_r0 + delta f(t / t_f), f = 6 tau^5 - 15 tau^4 + 10 tau^3, held at its end points outside
[0, t_f] (controllers.trajectory.Quintic): no states, outputs depending on time only. The reference is C2;
its third derivative jumps at each t_f, which an adaptive solver handles by its step-size control. No time
event is declared there: nothing discrete changes, and the continuous reference (the oracle the Model
Exchange path is judged against) does not split its integration at t_f either.
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import DefaultExperiment, Fmi3SlaveBase

from fmus_me.catalog import TRAJECTORY_TABLE
from fmus_me.fmi3 import MeModel
from fmus_me.glue import robot_of
from fmus_me.kinds import declare_quintic, quintic_of
from fmus_me.runtime_me import me_description
from plant.parameters import robot_info


class QuinticTrajectoryME(MeModel, Fmi3SlaveBase):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        nt = info.n_theta
        table = TRAJECTORY_TABLE[info.name]
        self.description = me_description(info, "Trajectory", f"quintic reference of table '{table}' for preset "
                                                               f"{info.name}")
        tu = list(info.theta_units)
        j = [f"joint {k + 1}" for k in range(nt)]
        quintic = declare_quintic(self, info)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=quintic.t_final, tolerance=1e-6)
        for name, unit, what in (("theta_ref", tu, "angle"), ("theta_ref_dot", info.rate_units(tu), "speed"),
                                 ("theta_ref_ddot", [u + "/s2" for u in tu], "acceleration")):
            self.add_output(name, size=nt, unit=unit, states=(), description=[f"reference {what} of {x}" for x in j])
        self.add_constant("_quintic", None)  # rebuilt from the parameters at initialization

    def validate_parameters(self):
        self._quintic = quintic_of(self)

    def derivatives(self):
        return None

    def outputs(self):
        self.theta_ref, self.theta_ref_dot, self.theta_ref_ddot = self._quintic.evaluate(self.time)
