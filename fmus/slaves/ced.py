"""``<Robot>CED``: the coupled-error-dynamics modal PD/PID controller of Mishra (2022), paper §III
(controllers.ced_controller.CEDController; gains from controllers.ced, eqs 10-25, 31).

u = Kv theta_e' + Kp theta_e [+ KI z] [+ feed-forward] with the full 2 x 2 CED gain matrices, designed at
the representative point (``design_theta``, ``design_theta_dot``; default the mid-trajectory state of the
paper's Table 2 motion, t_f / 2) for the error bound ``theta_2e``, with the eq-1a parameters read from the
preset with the assumed payload. The designed matrices are outputs (``gain_Kp``, ``gain_Kv``, ``gain_KI``,
row-major) so that Table 3/4 can be read off the FMU. Sampled use and hold modes:
fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np

from controllers.constructors import CED_CONVENTIONS, CED_FEEDFORWARD
from controllers.trajectory import table_trajectory
from fmus import runtime as rt
from fmus.catalog import TRAJECTORY_TABLE
from fmus.runtime import ControllerSlave


class CEDSlave(ControllerSlave):
    kind = "CED"

    def declare_parameters(self):
        info = self._info
        quintic, _ = table_trajectory(TRAJECTORY_TABLE[info.name])
        th, thd, _ = quintic.evaluate(0.5 * quintic.t_final)
        j = [info.joint(k) for k in range(info.n_theta)]
        self.add_parameter("Kp_diag", size=2, unit="N.m/rad", start=[289.0, 121.0],
                           description=[f"chosen diagonal entry of Kp for {x} (Table 3)" for x in j])
        self.add_parameter("theta_2e", unit="rad", start=0.0, description="error bound of the design (Table 3: 0 or 0.1)")
        self.add_parameter("pid", unit="1", start=0.0, min=0.0, max=1.0, description="1: add K_I of eq 31 (PID)")
        self.add_parameter("convention", unit="1", start=0.0, min=0.0, max=1.0,
                           description="frozen coefficients: " + rt.codes_text(CED_CONVENTIONS))
        self.add_parameter("feedforward", unit="1", start=0.0, min=0.0, max=2.0,
                           description="feed-forward: " + rt.codes_text(CED_FEEDFORWARD))
        self.add_parameter("design_theta", size=2, unit="rad", start=th,
                           description=[f"design-point angle of {x}" for x in j])
        self.add_parameter("design_theta_dot", size=2, unit="rad/s", start=thd,
                           description=[f"design-point speed of {x}" for x in j])
        rt.declare_payload(self, info, "assumed_payload", "payload the design assumes")

    def declare_diagnostics(self):
        for name, unit, what in (("gain_Kp", "N.m/rad", "Kp"), ("gain_Kv", "N.m.s/rad", "Kv"),
                                 ("gain_KI", "N.m/(rad.s)", "KI (0 for PD)")):
            self.add_output(name, size=4, unit=unit, initial="calculated", derived=True,
                            description=[f"designed {what} entry ({r}, {c})" for r in (1, 2) for c in (1, 2)])

    def check_parameters(self):
        self.require_positive("Kp_diag")
        self.require_nonnegative("theta_2e", "assumed_payload_mass")
        rt.require_psd(self, "assumed_payload_inertia")

    def set_diagnostics(self, ctrl):
        self.gain_Kp[:] = np.ravel(ctrl.Kp)
        self.gain_Kv[:] = np.ravel(ctrl.Kv)
        self.gain_KI[:] = 0.0 if ctrl.KI is None else np.ravel(ctrl.KI)
