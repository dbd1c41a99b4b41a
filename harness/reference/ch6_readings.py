"""The §6.4.6 arm under the readings the seed leaves open, built directly from plant/ and controllers/ (the
catalog FMUs fix the preset options, so these variants have no scenario): the lost Fig. 6.5 (where the
forearm springs sit, adaptive-ch6.md C1), the twist convention (C2) and the start state (A5: undeflected, or
the static deflection under gravity). harness.studies.continuous_study runs each under the continuous
reference (harness.reference.continuous) for both initial sets.

Imports: numpy, plant, controllers.
"""
from __future__ import annotations

import numpy as np

from controllers.adaptive import ch6_controller
from controllers.trajectory import table_trajectory
from plant.analysis import quasi_static_deflection
from plant.dynamics import Dynamics
from plant.presets import CH6_PAYLOAD_TRUE, initial_configuration, preset

__all__ = ["CH6_READINGS", "CH6_PAYLOAD_TRUE", "ch6_loop"]

CH6_READINGS = (
    ("scenario readings (A, link3, undeflected)", {}, False),
    ("forearm springs on link 4 (adaptive-ch6.md C1)", {"forearm_springs_at": "link4"}, False),
    ("twist convention B (C2)", {"twist_convention": "B"}, False),
    ("start from the static deflection (A5)", {}, True),
)
"""(label, preset options, start from the static deflection?) of each reading, varied one at a time."""


def ch6_loop(initial: str, options: dict, static_start: bool, **controller_options):
    """(Dynamics of the true arm, the §6.4.6 controller with the ``initial`` estimate set, the Table 6.10
    trajectory, x0 = [q0; qd0]) of the ch6-6link preset with ``options``; ``static_start``: the joint
    springs start at the quasi-static deflection of the start pose instead of undeflected;
    ``controller_options`` go to the controller only (e.g. its termination threshold)."""
    dyn = Dynamics(preset("ch6-6link", **options))
    ctrl = ch6_controller("ch6-6link", initial=initial, **options, **controller_options)
    traj, _ = table_trajectory("ch6-6link")
    q0 = initial_configuration("ch6-6link", **options)
    if static_start:
        q0[dyn.nt:] = quasi_static_deflection(dyn, q0[:dyn.nt])
    return dyn, ctrl, traj, np.concatenate([q0, np.zeros(dyn.nq)])
