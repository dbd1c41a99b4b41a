"""``<Robot>CTCME``: computed-torque control (paper eqs 26-27, 31; controllers.ctc.CTCController)

u = M(theta)(theta_r'' + Kv e' + Kp e + KI z) + n(theta, theta') + D theta' + Kc theta, e = theta_r - theta, on
the controller's assumed model; the integral z' = e is the FMU's continuous state (KI = 0 on every joint: PD,
the state stays 0).

The Model Exchange twin of fmus/slaves/ctc.py: the same parameters (fmus.kinds.CTCParameters) less the
co-simulation's sample and hold (``sample_interval``, ``output_delay``), plus ``event_interval``; the law is
evaluated at every call of the master (fmus/runtime_me.py).
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import Fmi3SlaveBase

from fmus_me.kinds import CTCParameters
from fmus_me.runtime_me import MeController


class CTCME(CTCParameters, MeController, Fmi3SlaveBase):
    """Parameters and diagnostics: fmus.kinds.CTCParameters (shared with the co-simulation twin)."""
