"""``<Robot>Lyapunov``: the modified Lyapunov controller of report Ch. 5 (eq 5.46, the §9 algorithm;
controllers.lyapunov.LyapunovModifiedController) for the T3-776 cases.

u = f1 + A1^-1 u1 + C* u2 + u3 on the controller's assumed model (the preset with the ``assumed_payload_*``
payload; the report's controller assumes 68 kg against the plant's 91 kg), with the gains over
[theta; beta] in the report's sign (Kp, Kv < 0, KI > 0), Q = blkdiag(Q1, Q2, Q3) and P from eq 5.43. Defaults:
the report's Case 1/2/3 designs (controllers.lyapunov.T3776_CASE_DESIGNS: poles, Q, C* = C+ for Case 1,
0 otherwise). The controller's state is e3 = -int e1 dt; ``guard_count`` counts the evaluations where
eta' eta fell below ``eta_threshold`` (u3 = 0). Sampled use and hold modes: fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from controllers.constructors import C_STAR
from controllers.lyapunov import t3776_case_controller
from fmus import runtime as rt
from fmus.runtime import ControllerSlave


class LyapunovSlave(ControllerSlave):
    kind = "Lyapunov"

    def declare_parameters(self):
        info = self._info
        case = int(info.name[-1])
        ref = t3776_case_controller(case)
        coords = [info.joint(k) for k in range(info.n_theta)] + list(info.beta_labels)
        n = len(coords)
        Q = ref.Q.diagonal()
        for name, unit, value, what in (("Kp", "1/s2", ref.kp, "position gain (< 0)"),
                                        ("Kv", "1/s", ref.kv, "velocity gain (< 0)"),
                                        ("KI", "1/s3", ref.ki, "integral gain (> 0)"),
                                        ("Q1", "1", Q[:n], "Q1 (position block of Q)"),
                                        ("Q2", "1", Q[n:2 * n], "Q2 (velocity block of Q)"),
                                        ("Q3", "1", Q[2 * n:], "Q3 (integral block of Q)")):
            self.add_parameter(name, size=n, unit=unit, start=value, description=[f"{what} on {c}" for c in coords])
        self.add_parameter("c_star", unit="1", start=float(C_STAR.index(ref.c_star)), min=0.0, max=1.0,
                           description="C* of eq 5.46: " + rt.codes_text(C_STAR) + " (C+ of eq 5.49)")
        self.add_parameter("eta_threshold", unit="1", start=ref.eta_threshold, min=0.0,
                           description="u3 = 0 when eta' eta is at or below this")
        self.add_parameter("eta_damping", unit="1", start=ref.eta_damping, min=0.0,
                           description="delta of the damped u3 = -(mu / (eta' eta + delta)) eta (0: eq 5.60)")
        rt.declare_payload(self, info, "assumed_payload", "payload the controller's model assumes", mass=68.0)

    def declare_diagnostics(self):
        self.add_output("guard_count", unit="1", initial="calculated", derived=True,
                        description="evaluations with eta' eta at or below eta_threshold (u3 = 0)")

    def check_parameters(self):
        self.require_nonnegative("assumed_payload_mass", "eta_threshold", "eta_damping")
        rt.require_psd(self, "assumed_payload_inertia")

    def set_diagnostics(self, ctrl):
        self.guard_count = float(ctrl.guard_count)
