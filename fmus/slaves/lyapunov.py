"""``<Robot>Lyapunov``: the modified Lyapunov controller of report Ch. 5 (eq 5.46, the §9 algorithm;
controllers.lyapunov.LyapunovModifiedController) for the T3-776 cases.

u = f1 + A1^-1 u1 + C* u2 + u3 on the controller's assumed model (the preset with the ``assumed_payload_*``
payload; the report's controller assumes 68 kg against the plant's 91 kg), with the gains over
[theta; beta] in the report's sign (Kp, Kv < 0, KI > 0), Q = blkdiag(Q1, Q2, Q3) and P from eq 5.43. Defaults:
the report's Case 1/2/3 designs (controllers.lyapunov.T3776_CASE_DESIGNS: poles, Q, C* = C+ for Case 1,
0 otherwise). The controller's state is e3 = -int e1 dt; ``guard_count`` counts the evaluations where
eta' eta fell below ``eta_threshold`` (u3 = 0). Sampled use and hold modes: fmus.runtime.ControllerSlave.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from fmus.kinds import LyapunovParameters
from fmus.runtime import ControllerSlave


class LyapunovSlave(LyapunovParameters, ControllerSlave):
    """Parameters and diagnostics: fmus.kinds.LyapunovParameters (shared with the Model Exchange twin)."""
