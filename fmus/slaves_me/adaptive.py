"""``<Robot>Adaptive``/``<Robot>NonAdaptiveME``: the payload-adaptive controller of report §6.3 with the parameter hold of
§6.5 and the estimation termination of §6.6, or its non-adaptive variant of §6.7
(controllers.adaptive.AdaptiveController; the build setting ``adaptive`` chooses)

The continuous states are the controller's: the integrals int(q - q_r), the estimator [eta; R^-1], the Z0/U
running integrals and the flags the law keeps among them; ``on_sample`` (the first-sample momenta, the
parameter hold every ``model_update_interval``, the termination check) fires as time events at the law's
own update instants (fmus/runtime_me.py). With model_update_interval = 0 and no termination (the §6.4.6
baseline, "update effect omitted") only the first event, at the start time, remains.

The Model Exchange twin of fmus/slaves/adaptive.py: the same parameters (fmus.kinds.AdaptiveParameters) less the
co-simulation's sample and hold (``sample_interval``, ``output_delay``), plus ``event_interval``; the law is
evaluated at every call of the master (fmus/runtime_me.py).
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import Fmi3SlaveBase

from fmus_me.kinds import AdaptiveParameters
from fmus_me.runtime_me import MeController


class AdaptiveME(AdaptiveParameters, MeController, Fmi3SlaveBase):
    """Parameters and diagnostics: fmus.kinds.AdaptiveParameters (shared with the co-simulation twin)."""
