"""``<Robot>Adaptive`` and ``<Robot>NonAdaptive``: the payload-adaptive controller of report §6.3 with the
parameter hold of §6.5 and the estimation termination of §6.6, or its non-adaptive variant of §6.7
(controllers.adaptive.AdaptiveController; the build setting ``adaptive`` chooses).

The controller's known model is the preset without payload; the payload enters through its 10 parameters
a = [m, m r, I_p] (eq 6.14, about the gripper point, payload axes), estimated by least squares from the
initial estimate ``initial_estimate_*`` (Adaptive: Table 6.11's zero set; NonAdaptive: the fixed Table 6.12
overestimate). ``model_update_interval`` > 0 is the report's parameter hold (design mode A: fresh state
feedback, model terms refreshed every interval); ``termination_threshold`` > 0 stops the estimation when
trace(R) falls by less than it over one update (§6.6; 0: never). Defaults follow ch6_controller: the §6.4.6
baseline (rho = 1e-3, R0 = 1e3 I, continuous update, no termination; §6.6 uses model_update_interval = 0.01,
rho = 1e-6, R0 = 1e4, threshold 0.5). Outputs besides the command: the estimate, trace(R), whether it is
still estimating and when it stopped. Sampled use and hold modes: fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from fmus.kinds import AdaptiveParameters
from fmus.runtime import ControllerSlave


class AdaptiveSlave(AdaptiveParameters, ControllerSlave):
    """Parameters and diagnostics: fmus.kinds.AdaptiveParameters (shared with the Model Exchange twin)."""
