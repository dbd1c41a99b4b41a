"""``<Robot>PID``: independent-joint PD/PID control (paper eq 31; controllers.pid.PIDController).

u = Kp e + Kv e' + KI int(e) [+ gravity feed-forward], e = theta_r - theta, per joint. Defaults: Kp = (289,
121) N m/rad, Kv = (34, 22) N m s/rad (2 sqrt(Kp), paper Table 3) and KI = Kp Kv (eq 31); KI = 0 on every
joint gives the PD law. ``gravity_feedforward`` adds g(theta) of the rigid model with the assumed payload.
Sampled use and hold modes: fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from fmus.kinds import PIDParameters
from fmus.runtime import ControllerSlave


class PIDSlave(PIDParameters, ControllerSlave):
    """Parameters and diagnostics: fmus.kinds.PIDParameters (shared with the Model Exchange twin)."""
