"""``<Robot>PIDME``: independent-joint PD/PID control (paper eq 31; controllers.pid.PIDController)

u = Kp e + Kv e' + KI z [+ gravity feed-forward], e = theta_r - theta, per joint; z' = e is the FMU's continuous
state (KI = 0 on every joint: PD, the state stays 0).

The Model Exchange twin of fmus/slaves/pid.py: the same parameters (fmus.kinds.PIDParameters) less the
co-simulation's sample and hold (``sample_interval``, ``output_delay``), plus ``event_interval``; the law is
evaluated at every call of the master (fmus/runtime_me.py).
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import Fmi3SlaveBase

from fmus_me.kinds import PIDParameters
from fmus_me.runtime_me import MeController


class PIDME(PIDParameters, MeController, Fmi3SlaveBase):
    """Parameters and diagnostics: fmus.kinds.PIDParameters (shared with the co-simulation twin)."""
