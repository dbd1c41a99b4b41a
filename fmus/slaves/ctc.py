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

from fmus.kinds import CTCParameters
from fmus.runtime import ControllerSlave


class CTCSlave(CTCParameters, ControllerSlave):
    """Parameters and diagnostics: fmus.kinds.CTCParameters (shared with the Model Exchange twin)."""
