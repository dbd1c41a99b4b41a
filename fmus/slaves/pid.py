"""``<Robot>PID``: independent-joint PD/PID control (paper eq 31; controllers.pid.PIDController).

u = Kp e + Kv e' + KI int(e) [+ gravity feed-forward], e = theta_r - theta, per joint. Defaults: Kp = (289,
121) N m/rad, Kv = (34, 22) N m s/rad (2 sqrt(Kp), paper Table 3) and KI = Kp Kv (eq 31); KI = 0 on every
joint gives the PD law. ``gravity_feedforward`` adds g(theta) of the rigid model with the assumed payload.
Sampled use and hold modes: fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np

from controllers.constructors import PID_FEEDFORWARD
from fmus import runtime as rt
from fmus.runtime import ControllerSlave


class PIDSlave(ControllerSlave):
    kind = "PID"

    def declare_parameters(self):
        info = self._info
        nt = info.n_theta
        kp, kv = np.array([289.0, 121.0])[:nt], np.array([34.0, 22.0])[:nt]
        j = [info.joint(k) for k in range(nt)]
        self.add_parameter("Kp", size=nt, unit="N.m/rad", start=kp, description=[f"proportional gain of {x}" for x in j])
        self.add_parameter("Kv", size=nt, unit="N.m.s/rad", start=kv, description=[f"derivative gain of {x}" for x in j])
        self.add_parameter("KI", size=nt, unit="N.m/(rad.s)", start=kp * kv,
                           description=[f"integral gain of {x} (eq 31: Kp Kv; 0 on every joint: PD)" for x in j])
        self.add_parameter("gravity_feedforward", unit="1", start=0.0, min=0.0, max=2.0,
                           description="static load feed-forward: " + rt.codes_text(PID_FEEDFORWARD))
        rt.declare_payload(self, info, "assumed_payload", "payload the feed-forward model assumes")

    def check_parameters(self):
        self.require_nonnegative("Kp", "Kv", "KI", "assumed_payload_mass")
        rt.require_psd(self, "assumed_payload_inertia")
