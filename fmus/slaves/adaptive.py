"""``<Robot>Adaptive`` and ``<Robot>NonAdaptive``: the payload-adaptive controller of report §6.3 with the
parameter hold of §6.5 and the estimation termination of §6.6, or its non-adaptive variant of §6.7
(controllers.adaptive.AdaptiveController; the build setting ``adaptive`` chooses).

The controller's known model is the preset without payload; the payload enters through its 10 parameters
a = [m, m r, I_p] (eq 6.14, about the gripper point, payload axes), estimated by least squares from the
initial estimate ``initial_estimate_*`` (Adaptive: Table 6.11's zero set; NonAdaptive: the fixed Table 6.12
overestimate). ``model_update_interval`` > 0 is the report's parameter hold (design mode A: fresh state
feedback, model terms refreshed every interval); ``termination_threshold`` > 0 stops the estimation when
trace(R) falls by less than it over one update (§6.6; 0: never). Defaults follow ch6_controller: the §6.4.6
baseline (rho = 1e-3, R0 = 1e3 I, continuous update, no termination; §6.6 uses model_update_interval = 0.01,
rho = 1e-6, R0 = 1e4, threshold 0.5). Outputs besides the command: the estimate, trace(R), whether it is
still estimating and when it stopped. Sampled use and hold modes: fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np

from controllers.adaptive import ch6_controller
from controllers.estimation import TerminationRule
from fmus.runtime import ControllerSlave

A_UNITS = ["kg"] + ["kg.m"] * 3 + ["kg.m2"] * 6
A_NAMES = ["m", "m r_x", "m r_y", "m r_z", "I_pxx", "I_pxy", "I_pxz", "I_pyy", "I_pyz", "I_pzz"]


class AdaptiveSlave(ControllerSlave):
    def model_kind(self) -> str:
        return "Adaptive" if self.settings.get("adaptive", True) else "NonAdaptive"

    def declare_parameters(self):
        info = self._info
        adaptive = self.settings.get("adaptive", True)
        ref = ch6_controller(info.name, adaptive=adaptive)
        coords = [info.joint(k) for k in range(info.n_theta)] + list(info.beta_labels)
        self.add_parameter("Kp", size=len(coords), unit="1/s", start=ref.kp,
                           description=[f"gain on the velocity error of {c} (report's K_p, eq 6.71)" for c in coords])
        self.add_parameter("KI", size=len(coords), unit="1/s2", start=ref.ki,
                           description=[f"gain on the position error of {c} (report's K_I)" for c in coords])
        self.add_parameter("rho", unit="1", start=ref.rho, description="weight of the tracking part of V (eq 6.83)")
        self.add_parameter("alpha1", unit="1", start=ref.alpha1, description="decay rate of the u3 condition (6.101)")
        self.add_parameter("sigma", unit="1/s", start=ref.sigma, min=0.0, description="forgetting rate (6.42)")
        self.add_parameter("R0", unit="1", start=float(ref.R0), description="initial R = R0 I (6.52)")
        a0 = ref.a0
        self.add_parameter("initial_estimate", size=10, unit=A_UNITS, start=a0,
                           description=[f"initial payload estimate {n} (eq 6.14, about the gripper point)"
                                        for n in A_NAMES])
        self.add_parameter("model_update_interval", unit="s", start=0.0, min=0.0,
                           description="parameter-hold interval of the model terms (0: continuous; mode A)")
        self.add_parameter("termination_threshold", unit="1", start=0.0, min=0.0,
                           description="stop estimating when trace(R) falls by less than this per update (0: never)")
        self.add_parameter("u3_guard", unit="1", start=ref.u3_guard, min=0.0,
                           description="e_theta' e_theta at or below which u3 = 0 ((rad/s)^2)")

    def declare_diagnostics(self):
        self.add_output("payload_estimate", size=10, unit=A_UNITS, initial="calculated", derived=True,
                        description=[f"payload estimate {n}" for n in A_NAMES])
        self.add_output("trace_R", unit="1", initial="calculated", derived=True,
                        description="trace of the covariance R")
        self.add_output("estimating", unit="1", initial="calculated", derived=True,
                        description="1 while the payload is estimated")
        self.add_output("estimation_stop_time", unit="s", initial="calculated", derived=True,
                        description="time estimation stopped (-1: not stopped)")
        self.add_output("trace_R_at_stop", unit="1", initial="calculated", derived=True,
                        description="trace(R) when estimation stopped (-1: not stopped)")
        self.add_constant("_diagnostics", [])  # [estimator state, estimate, trace R] of the last sample

    def check_parameters(self):
        self.require_positive("rho", "alpha1", "R0")
        self._diagnostics = []

    def set_diagnostics(self, ctrl):
        # What ctrl.estimation_summary(xc) reports, from one unpacking of the estimator state (the same
        # functions on the same numbers), and only when that state changed since the last sample: it is
        # frozen once estimation stops, and between model updates of the parameter hold.
        xc = ctrl.xc
        est = xc[ctrl._sl["est"]]
        memo = self._diagnostics
        if memo and np.array_equal(memo[0], est):
            a, trace = memo[1], memo[2]
        else:
            Lam, eta = ctrl.ls.unpack(est)
            a, trace = ctrl.ls.estimate(Lam, eta), ctrl.ls.trace_R(Lam)
            memo[:] = (est.copy(), a, trace)
        term = xc[ctrl._sl["term"]]
        stopped = TerminationRule.stopped(term)
        self.payload_estimate[:] = a
        self.trace_R = float(trace)
        self.estimating = 1.0 if ctrl.estimating(xc) else 0.0
        self.estimation_stop_time = float(term[5]) if stopped else -1.0
        self.trace_R_at_stop = float(term[6]) if stopped else -1.0

