"""What no controller can do: the restoring acceleration, the critical angle and the
roll rate a recovery needs, the points they rule out (layer: studies).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from moto_cosim import model

__all__ = [
    'TOL',
    'mirrored',
    'restoring_acceleration',
    'critical_angle',
    'required_roll_rate',
    'ruled_out',
]


#: Converged if max_i ``|x_i(t_stop)|`` < TOL (the sweeps' default).
TOL = 1e-2


def restoring_acceleration(alpha: float, psi_beta_max: float,
                           params: Optional[model.Params] = None) -> float:
    """``G(alpha)``: the smallest roll acceleration any admissible steering gives, rad/s^2.

    ``G = (g sin a + v^2 cos a min_{|s| <= B} s (1 + p s sin a)) / p`` for
    ``0 <= a <= pi/2``, ``B = psi_beta_max``: the ``u``-free part of
    ``psi_alpha'`` in (2.2), minimised over the admissible path curvature.
    Negative where steering can stop a roll towards ``+alpha``.
    """
    prm = params or model.Params()
    sa, co = math.sin(alpha), math.cos(alpha)
    B = float(psi_beta_max)
    cands = [-B, B]
    if sa > 0 and 1.0 / (2.0 * prm.p * sa) <= B:
        cands.append(-1.0 / (2.0 * prm.p * sa))
    m = min(s * (1.0 + prm.p * s * sa) for s in cands)
    return (prm.g * sa + prm.v ** 2 * co * m) / prm.p


def critical_angle(psi_beta_max: float, params: Optional[model.Params] = None) -> float:
    """``alpha1``, rad: the largest zero of :func:`restoring_acceleration` in (0, pi/2).

    Above it gravity wins over every steering with ``|psi_beta| <= psi_beta_max``.
    """
    from scipy.optimize import brentq

    grid = np.linspace(model.FALL_ANGLE, 0.0, 2001)
    vals = [restoring_acceleration(a, psi_beta_max, params) for a in grid]
    for i in range(1, len(grid)):
        if vals[i] <= 0.0:
            if vals[i] == 0.0:
                return float(grid[i])
            return float(brentq(restoring_acceleration, grid[i], grid[i - 1],
                                args=(psi_beta_max, params), xtol=1e-14))
    return 0.0


def required_roll_rate(alpha0: float, psi_beta_max: float,
                       params: Optional[model.Params] = None) -> float:
    """``r_min(alpha0) = sqrt(-2 integral_{alpha0}^{alpha1} min(G, 0))``, rad/s (alpha0 >= 0).

    A point with ``r0 > r_min`` falls whatever the steering (:func:`ruled_out`).
    """
    from scipy.integrate import quad

    a1 = critical_angle(psi_beta_max, params)
    if alpha0 >= a1:
        return 0.0
    val, _ = quad(lambda a: min(restoring_acceleration(a, psi_beta_max, params), 0.0),
                  alpha0, a1, limit=200, epsabs=1e-12, epsrel=1e-10)
    return math.sqrt(max(-2.0 * val, 0.0))


def mirrored_state(x0, psi_beta_max, tol):
    """``(psi_beta, alpha, psi_alpha)`` of ``x0`` mirrored to ``alpha >= 0``.

    The model is odd in (psi_beta, alpha, psi_alpha, u), so a necessary condition
    is stated for alpha >= 0 only. None when no condition applies: ``x0`` outside
    the limit ``|psi_beta| <= psi_beta_max`` (1/m) or ``|alpha0| < tol`` (rad).
    """
    pb, a, pa = mirrored(x0)
    if abs(pb) > psi_beta_max or a < tol:
        return None
    return pb, a, pa


def mirrored(x0):
    """``(psi_beta, alpha, psi_alpha)`` of ``x0`` mirrored to ``alpha >= 0`` (no condition)."""
    _, pb, a, pa = (float(v) for v in x0)
    if a < 0:
        pb, a, pa = -pb, -a, -pa
    return pb, a, pa


def ruled_out(x0: Sequence[float], psi_beta_max: float,
              params: Optional[model.Params] = None, tol: float = TOL) -> str:
    """The necessary condition that rules a recovery of ``x0`` out, or ``''``.

    Parameters
    ----------
    x0 : sequence of 4 floats
        (beta0, psi_beta0, alpha0, psi_alpha0), (rad, 1/m, rad, rad/s),
        ``|psi_beta0| <= psi_beta_max``.
    psi_beta_max : float
        The bound on ``|psi_beta|``, 1/m.
    params : moto_cosim.model.Params or None
    tol : float
        The convergence tolerance (a point with ``|alpha0| < tol`` is never
        ruled out: alpha only has to stay put).

    Returns
    -------
    str
        ``''``, or ``"roll-energy: r0 = ... rad/s > r_min = ... rad/s"`` where
        ``r0 = psi_alpha0 - k cos(alpha0) (psi_beta0 + B)`` (sign-mirrored for
        ``alpha0 < 0``) and ``r_min`` is :func:`required_roll_rate`.
    """
    prm = params or model.Params()
    state = mirrored_state(x0, psi_beta_max, tol)
    if state is None:
        return ""
    pb, a, pa = state
    k = prm.c * prm.v / prm.p
    r0 = pa - k * math.cos(a) * (pb + psi_beta_max)
    if r0 <= 0.0:
        return ""
    rmin = required_roll_rate(a, psi_beta_max, prm)
    if r0 > rmin:
        return "roll-energy: r0 = %.4g rad/s > r_min = %.4g rad/s" % (r0, rmin)
    return ""
