"""``<Robot>CTC``: computed-torque control (paper eqs 26-27, 31; controllers.ctc.CTCController).

u = M(theta)(theta_r'' + Kv e' + Kp e + KI z) + n(theta, theta') + D theta' + Kc theta, e = theta_r - theta,
on the controller's *assumed* model: the preset's rigid part with the payload given by the
``assumed_payload_*`` parameters (beta is not fed back). Output u' = K_t^-1 u (``voltage``) and u
(``torque``). Gains per joint, KI = 0 on every joint gives the PD law (no state).

Default gains: two-link presets Kp = (289, 121), Kv = 2 sqrt(Kp) (paper Table 3, eq 27); T3-776 cases the
error polynomial of the Ch. 5 nominal poles ((-3, -6, -7) for Case 1, (-3, -4, -5) otherwise) with the
Ch. 5 controller's 68 kg payload; Ch. 6 presets the poles (-3, -4) of the Ch. 6 error system (PD) with the
Table 6.11 true payload (CTC there is the known-payload baseline). Sampled use and hold modes:
fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from controllers.constructors import ctc_default_gains
from fmus import runtime as rt
from fmus.runtime import ControllerSlave
from plant.presets import CH6_PAYLOAD_TRUE, payload_from_table


class CTCSlave(ControllerSlave):
    kind = "CTC"

    def declare_parameters(self):
        info = self._info
        nt = info.n_theta
        kp, kv, ki = ctc_default_gains(info.name, nt)
        j = [info.joint(k) for k in range(nt)]
        self.add_parameter("Kp", size=nt, unit="1/s2", start=kp, description=[f"proportional gain of {x}" for x in j])
        self.add_parameter("Kv", size=nt, unit="1/s", start=kv, description=[f"derivative gain of {x}" for x in j])
        self.add_parameter("KI", size=nt, unit="1/s3", start=ki,
                           description=[f"integral gain of {x} (0 on every joint: PD)" for x in j])
        body, mass = None, None
        if info.name.startswith("ch6"):
            body = payload_from_table(CH6_PAYLOAD_TRUE)
        elif info.name.startswith("t3776"):
            mass = 68.0
        rt.declare_payload(self, info, "assumed_payload", "payload the controller's model assumes", mass=mass,
                           body=body)

    def check_parameters(self):
        self.require_positive("Kp")
        self.require_nonnegative("Kv", "KI", "assumed_payload_mass")
        rt.require_psd(self, "assumed_payload_inertia")
