"""Admissible functions for assumed-mode links (report §3.1, eqs 3.10, 3.24-3.25).

All shapes satisfy the geometric boundary conditions of a link clamped at its joint, phi(0) = phi'(0) = 0
(lines 946-950), and are functions of the normalised coordinate s = r / L.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq


def _clamped_free_roots(n: int) -> np.ndarray:
    """Roots of 1 + cos(b) cosh(b) = 0 (clamped-free Euler-Bernoulli beam): 1.8751, 4.6941, ..."""
    f = lambda b: 1.0 + np.cos(b) * np.cosh(b)  # noqa: E731
    roots = []
    for i in range(n):
        guess = (2 * i + 1) * np.pi / 2
        roots.append(brentq(f, guess - 1.0, guess + 1.0) if i < 1 else brentq(f, guess - 0.5, guess + 0.5))
    return np.array(roots)


def mode_shapes(kind: str, n: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return phi, dphi/ds, d2phi/ds2, each of shape (n, len(s)).

    * ``polynomial``: phi_i = s^(i+2), i = 0..n-1 (Rayleigh-Ritz with a complete polynomial basis);
    * ``report``: phi_1 = s^2, phi_2 = s^2 - 1.2 s^3 (the report's case study, line 1372);
    * ``beam``: clamped-free eigenfunctions cosh - cos - sigma (sinh - sin), normalised to phi(1) = +-2.
    """
    s = np.asarray(s, dtype=float)
    if kind == "polynomial":
        k = np.arange(2, n + 2)[:, None]
        phi = s[None, :] ** k
        d1 = k * s[None, :] ** (k - 1)
        d2 = k * (k - 1) * s[None, :] ** (k - 2)
        return phi, d1, d2
    if kind == "report":
        phi = np.array([s**2, s**2 - 1.2 * s**3])[:n]
        d1 = np.array([2 * s, 2 * s - 3.6 * s**2])[:n]
        d2 = np.array([2 + 0 * s, 2 - 7.2 * s])[:n]
        return phi, d1, d2
    if kind == "beam":
        b = _clamped_free_roots(n)[:, None]
        sig = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        x = b * s[None, :]
        phi = np.cosh(x) - np.cos(x) - sig * (np.sinh(x) - np.sin(x))
        d1 = b * (np.sinh(x) + np.sin(x) - sig * (np.cosh(x) - np.cos(x)))
        d2 = b**2 * (np.cosh(x) + np.cos(x) - sig * (np.sinh(x) + np.sin(x)))
        return phi, d1, d2
    raise ValueError(f"unknown mode shape family {kind!r}")
