"""``<Robot>CEDME``: the coupled-error-dynamics modal PD/PID controller of Mishra (2022), paper §III
(controllers.ced_controller.CEDController)

u = Kv theta_e' + Kp theta_e [+ KI z] [+ feed-forward] with the full 2 x 2 CED gain matrices designed at the
representative point; z' = theta_e is the FMU's continuous state (``pid`` = 0: PD, the state stays 0). The
designed matrices are outputs (``gain_Kp``, ``gain_Kv``, ``gain_KI``).

The Model Exchange twin of fmus/slaves/ced.py: the same parameters (fmus.kinds.CEDParameters) less the
co-simulation's sample and hold (``sample_interval``, ``output_delay``), plus ``event_interval``; the law is
evaluated at every call of the master (fmus/runtime_me.py).
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import Fmi3SlaveBase

from fmus_me.kinds import CEDParameters
from fmus_me.runtime_me import MeController


class CEDME(CEDParameters, MeController, Fmi3SlaveBase):
    """Parameters and diagnostics: fmus.kinds.CEDParameters (shared with the co-simulation twin)."""
