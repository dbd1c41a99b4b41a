"""Independent damped mass-spring oscillators, m x'' + c x' + k x = f, integrated by classic RK4.

All arguments are numpy arrays of one shape (one element per oscillator), so n oscillators cost
the same handful of vector operations as one.
"""
import math

import numpy as np


def acceleration(x, v, force, stiffness, mass, damping):
    """x'' = (f - c x' - k x) / m, element-wise."""
    return (force - damping * v - stiffness * x) / mass


def rk4_oscillator(x, v, force, stiffness, mass, damping, h, max_step):
    """Advance (x, v) over h with the force held, in n = ceil(h / max_step) equal RK4 sub-steps.

    Returns (x_new, v_new, n). The inputs are not modified.
    """
    n = max(1, math.ceil(h / max_step - 1e-9))
    dt = h / n
    for _ in range(n):
        a1 = acceleration(x, v, force, stiffness, mass, damping)
        x2, v2 = x + 0.5 * dt * v, v + 0.5 * dt * a1
        a2 = acceleration(x2, v2, force, stiffness, mass, damping)
        x3, v3 = x + 0.5 * dt * v2, v + 0.5 * dt * a2
        a3 = acceleration(x3, v3, force, stiffness, mass, damping)
        x4, v4 = x + dt * v3, v + dt * a3
        a4 = acceleration(x4, v4, force, stiffness, mass, damping)
        x = x + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return np.asarray(x, dtype=float), np.asarray(v, dtype=float), n
