"""``<Robot>CED``: the coupled-error-dynamics modal PD/PID controller of Mishra (2022), paper §III
(controllers.ced_controller.CEDController; gains from controllers.ced, eqs 10-25, 31).

u = Kv theta_e' + Kp theta_e [+ KI z] [+ feed-forward] with the full 2 x 2 CED gain matrices, designed at
the representative point (``design_theta``, ``design_theta_dot``; default the mid-trajectory state of the
paper's Table 2 motion, t_f / 2) for the error bound ``theta_2e``, with the eq-1a parameters read from the
preset with the assumed payload. The designed matrices are outputs (``gain_Kp``, ``gain_Kv``, ``gain_KI``,
row-major) so that Table 3/4 can be read off the FMU. Sampled use and hold modes:
fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from fmus.kinds import CEDParameters
from fmus.runtime import ControllerSlave


class CEDSlave(CEDParameters, ControllerSlave):
    """Parameters and diagnostics: fmus.kinds.CEDParameters (shared with the Model Exchange twin)."""
