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

Z0 and U (``regression_quadrature``): 0 (default) from the plant's running integrals, inputs
``regression_Xi``, ``regression_xi``, ``regression_time`` connected from the plant FMU (the scenario assembly
does it), exact at each sample; 1 integrated by the controller with the measurement held over its sample (the
left-endpoint rule, kept to measure the difference). With 0 and the inputs not connected (``regression_time``
still at its start value -1 at the first sample: the FMU alone, a system without the connections) the FMU
integrates them itself as with 1; connected but with a clock that does not advance with time (the plant's
integrals switched off) the step fails with a message naming them. ``regression_Z0`` and
``regression_U`` (derived) are Z0 and U of the last sample, for checking the identity Z0 a = U from outside.
The Model Exchange twin has the controller inside the ODE, where its own integrals are exact: it declares none
of these.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np

from fmus.kinds import AdaptiveParameters
from fmus.runtime import (REGRESSION_QUADRATURES, ControllerSlave, code, declare_regression_inputs, regression_names,
                          regression_units)


class AdaptiveSlave(AdaptiveParameters, ControllerSlave):
    """Parameters and diagnostics: fmus.kinds.AdaptiveParameters (shared with the Model Exchange twin), plus
    what only a sampled controller needs: the plant's running integrals of the regression (fmus/runtime.py,
    ``regression_quadrature`` 0, the default) as inputs, and Z0, U of the last sample as derived outputs (the
    identity Z0 a = U, eqs 6.40-6.41, checked from outside)."""

    def declare_parameters(self):
        super().declare_parameters()
        declare_regression_inputs(self, self._info)
        self.add_state("_regression_on", 0.0)  # 1: Z0, U from the plant's integrals (decided at the first sample)

    def declare_diagnostics(self):
        super().declare_diagnostics()
        info = self._info
        uZ, uU = regression_units(info)
        nZ, nU = regression_names(info)
        self.add_output("regression_Z0", size=len(uZ), unit=uZ, initial="calculated", derived=True,
                        description=[f"Z0 of the last sample ({c}; eq 6.40)" for c in nZ])
        self.add_output("regression_U", size=len(uU), unit=uU, initial="calculated", derived=True,
                        description=[f"U of the last sample on {c} (eq 6.41)" for c in nU])

    def check_parameters(self):
        super().check_parameters()
        code(self.regression_quadrature, "regression_quadrature", REGRESSION_QUADRATURES)

    def measurement(self):
        m, r = super().measurement()
        if int(self.regression_quadrature) == 0 and (self._samples == 0 or self._regression_on):
            m.integrals = np.concatenate((self.regression_Xi, self.regression_xi, [self.regression_time]))
        return m, r

    def step(self, t, h):
        if int(self.regression_quadrature) == 0:
            if self._samples == 0:  # the first sample decides: the plant's integrals reach this FMU or not
                self._regression_on = 1.0 if float(self.regression_time) >= 0.0 else 0.0
            on = bool(self._regression_on)
            if self._ctrl.plant_integrals != on:
                self._ctrl.use_plant_integrals(on)
            if on and self._samples and self._estimated():
                # the plant's clock (its integral of 1) must run with time since the start: else its
                # integrals stopped reaching this FMU and Z0, U would be wrong without a sign
                lag = float(self.regression_time) - (t - self._t0)
                if abs(lag) > 1e-9 * max(t - self._t0, h):
                    raise ValueError(
                        f"input regression_time = {float(self.regression_time):.9g} s at t = {t:.9g} s: the "
                        "plant's regression integrals (plant.regression_Xi, regression_xi, regression_time) do "
                        "not advance with time (plant.regression_integrals = 0?); connect them or set "
                        "regression_quadrature = 1")
        ok = super().step(t, h)
        self.regression_needed = 1.0 if self._ctrl.estimating() else 0.0
        return ok

    def _estimated(self) -> bool:
        """Whether the controller estimated over the last step (so the plant advanced its integrals)."""
        self._push_if_restored(self._ctrl)
        return self._ctrl.estimating()

    def initialize(self):
        super().initialize()
        self.regression_needed = 1.0 if self._ctrl.estimating() else 0.0

    def set_diagnostics(self, ctrl):
        super().set_diagnostics(ctrl)
        last = ctrl._last_regression
        if last is not None and last[0] is not None:
            self.regression_Z0[:] = np.ravel(last[0])
            self.regression_U[:] = last[1]
