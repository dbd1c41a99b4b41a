"""``<Robot>LyapunovME``: the modified Lyapunov controller of report Ch. 5 (eq 5.46;
controllers.lyapunov.LyapunovModifiedController) for the T3-776 cases

u = f1 + A1^-1 u1 + C* u2 + u3 on the controller's assumed model (68 kg against the plant's 91 kg); the
controller's state e3 = -int e1 dt (eq 5.21) is the FMU's continuous state, integrated with the plant's by
the master's solver (the law is stiff once eta is small: docs/controllers.md).

The Model Exchange twin of fmus/slaves/lyapunov.py: the same parameters (fmus.kinds.LyapunovParameters) less the
co-simulation's sample and hold (``sample_interval``, ``output_delay``), plus ``event_interval``; the law is
evaluated at every call of the master (fmus/runtime_me.py).
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import Fmi3SlaveBase

from fmus_me.kinds import LyapunovParameters
from fmus_me.runtime_me import MeController


class LyapunovME(LyapunovParameters, MeController, Fmi3SlaveBase):
    """Parameters and diagnostics: fmus.kinds.LyapunovParameters (shared with the co-simulation twin)."""
