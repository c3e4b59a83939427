"""The necessary conditions of the recovery study: proofs that no steering saves a point
(layer: studies).

A point the optimiser does not prove recoverable is *ruled out* when one of
these conditions holds (:func:`moto_cosim.studies.recovery.study.ruled_out` tries them in
order), else it stays *open*:

``roll-energy``
    the bound of the first round (:func:`moto_cosim.studies.recovery.physics.required_roll_rate`);
``barrier``
    a semipermeable curve in the plane of (alpha, z) that no admissible
    steering crosses (:func:`barrier`), with
    ``z = p psi_alpha - c v cos(alpha) psi_beta``.

The reduction behind the second one: the steering rate ``u`` enters (2.2)
only through ``psi_beta' = u`` and ``psi_alpha'``, and ``z`` does not contain
it (``z' = g sin a + s (v^2 cos a + c v z sin a / p) + s^2 v^2 sin a cos a
(p + c^2 / p)`` with ``s = psi_beta``), while ``alpha' = (z + c v cos(a) s) / p``.
So (alpha, z) is a plane system whose input is the curvature ``s`` itself,
any function of time with ``|s| <= B`` (``u`` is not bounded: psi_beta can be
moved as fast as wanted); beta does not act back. Every steering of the
plant is such an ``s(t)``, so a set of (alpha, z) that no ``s(t)`` leaves
(except by falling) and that holds no upright state proves that no steering
recovers a point inside it.

Their derivations are :func:`derivation_text` (the text of ``SECTION.md``).
"""

from __future__ import annotations

import math
from typing import Dict, Optional

from moto_cosim import model
from moto_cosim.studies.recovery.physics import mirrored, mirrored_state

__all__ = ["derivation_text", "plane_coordinates", "plane_rates", "slope_bounds", "barrier",
           "BarrierCurve", "barrier_curve"]

#: Longest time along a barrier curve, s: a curve that has not reached its ends by then
#: is not used (no verdict).
CURVE_TIME = 5.0
#: Grid points per part of a curve where the barrier condition is checked.
CHECK_POINTS = 400
#: Most evaluations of the plane system per part of a curve (no verdict beyond).
MAX_CALLS = 20000


class _TooLong(Exception):
    pass


class _NoSlope(Exception):
    pass


#: The margin below the point at which its curve is drawn (z units, m rad/s).
Z_MARGIN = 1e-3


def plane_coordinates(x0, params: model.Params) -> tuple:
    """``(alpha, z)`` of ``x0`` mirrored to ``alpha >= 0`` (rad, m rad/s).

    ``z = p psi_alpha - c v cos(alpha) psi_beta``, the coordinate of the plane
    system that the steering rate does not move (beta does not act back, and
    psi_beta moves at will): what makes two initial states alike for the
    barrier and for the optimiser.
    """
    pb, a, pa = mirrored(x0)
    return a, params.p * pa - params.c * params.v * math.cos(a) * pb


def plane_rates(alpha: float, z: float, s, params: model.Params):
    """``(alpha', z')`` of the plane system for a curvature ``s`` (1/m; float or array)."""
    p, c, v, g = params.p, params.c, params.v, params.g
    sa, ca = math.sin(alpha), math.cos(alpha)
    da = (z + c * v * ca * s) / p
    dz = (g * sa + s * (v * v * ca + c * v * z * sa / p)
          + s * s * v * v * sa * ca * (p + c * c / p))
    return da, dz


def slope_bounds(alpha: float, z: float, B: float, params: model.Params):
    """The slopes ``dZ/dalpha`` a barrier with the falling side above may have at (alpha, z).

    A curve ``z = Z(alpha)`` through (alpha, z) is crossed downwards by no
    ``|s| <= B`` iff ``z'(s) - Z' alpha'(s) >= 0`` for every such ``s``:
    ``Z' >= z'/alpha'`` where ``alpha'(s) < 0`` and ``Z' <= z'/alpha'`` where
    ``alpha'(s) > 0``, and ``z'(s) >= 0`` where ``alpha'(s) = 0``.

    Returns
    -------
    lo, hi : float
        The interval of admissible slopes (``lo > hi``: none; ``-inf`` /
        ``inf`` where one side has no ``s``).
    s_lo : float
        The curvature that attains ``lo`` (the steering along the curve).
    """
    p, c, v, g = params.p, params.c, params.v, params.g
    sa, ca = math.sin(alpha), math.cos(alpha)
    kap = c * v * ca
    L = v * v * ca + c * v * z * sa / p
    M = v * v * sa * ca * (p + c * c / p)
    s0 = -z / kap  # alpha'(s0) = 0

    def ratio(s):
        d = (z + kap * s) / p
        n = g * sa + L * s + M * s * s
        return n / d if d != 0.0 else math.copysign(math.inf, n) * (-1.0 if s < s0 else 1.0)

    # stationary points of the ratio: M kap s^2 + 2 M z s + (L z - g sa kap) = 0
    a2, a1, a0 = M * kap, 2.0 * M * z, L * z - g * sa * kap
    roots = []
    if abs(a2) > 1e-300:
        disc = a1 * a1 - 4.0 * a2 * a0
        if disc >= 0.0:
            r = math.sqrt(disc)
            roots = [(-a1 - r) / (2.0 * a2), (-a1 + r) / (2.0 * a2)]
    elif a1 != 0.0:
        roots = [-a0 / a1]
    n0 = g * sa + L * s0 + M * s0 * s0
    pole_inside = -B <= s0 <= B
    if s0 <= -B:
        lo, s_lo = -math.inf, -B
    else:
        cands = [-B] + [s for s in roots if -B < s < min(s0, B)] + ([B] if s0 > B else [])
        vals = [ratio(s) for s in cands]
        k = max(range(len(vals)), key=vals.__getitem__)
        lo, s_lo = vals[k], cands[k]
    if s0 >= B:
        hi = math.inf
    else:
        cands = [B] + [s for s in roots if max(s0, -B) < s < B] + ([-B] if s0 < -B else [])
        hi = min(ratio(s) for s in cands)
    if pole_inside and n0 < 0.0:  # alpha held while z falls: no barrier here
        lo, hi = math.inf, -math.inf
    return lo, hi, s_lo


def derivation_text(bounds: Dict[str, float], params: Optional[model.Params] = None) -> list:
    """The derivations of the conditions, Markdown lines (numbers from ``bounds``, 1/m)."""
    from moto_cosim.studies.recovery.physics import critical_angle

    params = params or model.Params()
    a1 = ", ".join("%.1f deg for %s" % (math.degrees(critical_angle(b, params)),
                                       "B = %.3f 1/m" % b if lb != "none" else "none")
                   for lb, b in bounds.items())
    return [
        "**Necessary condition 1, roll energy** (`roll-energy` in the column `ruled_out_by` "
        "of `points.csv`). For alpha0 >= 0 "
        "(alpha0 < 0 is the mirror image: (2.2) is odd in (x, u)), with k = c v / p and "
        "B = psi_beta_max, let q = psi_alpha - k cos(alpha) psi_beta: by (2.2) its derivative "
        "does not contain the steering rate u, which moves psi_beta alone. Then "
        "r = q - k B cos(alpha) -- the smallest roll rate that steering to full lock could "
        "give at once -- has r' = (g sin(alpha) + v^2 cos(alpha) psi_beta (1 + p psi_beta "
        "sin(alpha))) / p + (c v / p) sin(alpha) psi_alpha (psi_beta + B), whose last term is "
        ">= 0 while psi_alpha >= 0; so r' >= G(alpha) = (g sin(alpha) + v^2 cos(alpha) "
        "min_{|s| <= B} s (1 + p s sin(alpha))) / p, the largest restoring roll acceleration "
        "the steering can produce against gravity, and psi_alpha >= r. Hence "
        "d(r^2/2)/d alpha >= min(G, 0) while r > 0: if r0 = psi_alpha0 - k cos(alpha0) "
        "(psi_beta0 + B) > 0 and r0^2 / 2 > -(integral from alpha0 to alpha1 of min(G, 0) "
        "d alpha), where alpha1 is the largest zero of G (%s), r never reaches 0, the roll "
        "rate stays positive, alpha never decreases, passes alpha1, above which gravity "
        "beats every admissible steering, and the motorcycle falls whatever the steering. "
        "In a limit's map the dotted and dashed lines are this bound for psi_beta0 = -B and "
        "+B (a point above the dashed line is ruled out for every psi_beta0). With B = 1e3 "
        "1/m the bound rules out nothing in the box: a large steering jump can reverse any "
        "roll rate for a moment." % a1,
        "",
        "**Necessary condition 2, a barrier in the (alpha, z) plane** (`barrier` in "
        "`ruled_out_by`; `moto_cosim/studies/recovery/conditions.py`). With z = p psi_alpha - c v "
        "cos(alpha) psi_beta and s = psi_beta, (2.2) gives alpha' = (z + c v cos(alpha) s) / p "
        "and z' = g sin(alpha) + s (v^2 cos(alpha) + c v z sin(alpha) / p) + s^2 v^2 "
        "sin(alpha) cos(alpha) (p + c^2 / p): the steering rate u does not appear, and as u "
        "is not bounded, s can be any function of time with |s| <= B. Every steering of the "
        "plant is such an s(t), and beta does not act back, so if a set R of (alpha, z) is "
        "left by no s(t) except across the fall line alpha = pi/2 - 1e-3, and R holds no "
        "state of the upright box (|alpha| < tol, |z| <= (p + c v) tol), no steering "
        "recovers a point of R. For alpha0 > 0 (alpha0 < 0 is the mirror image) R is the "
        "set above a curve z = Z(alpha) from a *wall* point, where z = c v B cos(alpha) and "
        "alpha' >= 0 for every |s| <= B above it (R's left side), to the fall line (its "
        "right side). The curve is crossed downwards by no admissible s iff at each of its "
        "points z'(s) - Z' alpha'(s) >= 0 for all |s| <= B: Z' >= z'/alpha' where alpha'(s) "
        "< 0, Z' <= z'/alpha' where alpha'(s) > 0, z'(s) >= 0 where alpha'(s) = 0 (Nagumo's "
        "condition; the velocity set is the parabola arc s -> (alpha', z')). The curve "
        "through (alpha0, z0 - 1e-3) with the slope Z' = sup over alpha'(s) < 0 of z'/alpha' "
        "-- the path of the plane system under the steering that attains it, the best "
        "steering towards upright -- is traced in time both ways (LSODA, rtol 1e-10) to "
        "the wall and to the fall line; the point is ruled out when it gets to both ends "
        "within 5 s and the slope interval is not empty at every evaluation and at 800 "
        "points of the curve. The sup is taken over the ends of the s-interval and the two "
        "stationary points of z'/alpha' (roots of M c v cos(alpha) s^2 + 2 M z s + L z - "
        "g sin(alpha) c v cos(alpha) = 0, L and M the coefficients of s and s^2 in z'). "
        "Where a steering holds alpha (alpha' = 0) while z decreases, no curve passes and "
        "the point stays open; every point the optimiser proves recoverable is checked "
        "against the condition (none is ruled out, or the study stops with an error).",
    ]


class BarrierCurve:
    """A traced barrier curve ``z = Z(alpha)`` on ``[alpha_wall, alpha_fall]``.

    Attributes
    ----------
    ok : bool
        Whether the curve is a barrier from the wall to the fall line (checked
        at :data:`CHECK_POINTS` points of each part).
    reason : str
        Why not, or where it ends.
    alpha, z : ndarray
        The checked points, alpha increasing (rad, m rad/s).
    """

    def __init__(self, ok, reason, alpha=None, z=None):
        self.ok = ok
        self.reason = reason
        self.alpha = alpha
        self.z = z


def _trace(alpha0, z0, B, params, direction, t_max):
    """One part of the curve through (alpha0, z0): direction +1 to the wall, -1 to the fall."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from moto_cosim.outcomes import FALL_THRESHOLD

    kap = params.c * params.v

    calls = [0]

    def rhs(t, y):
        calls[0] += 1
        if calls[0] > MAX_CALLS:
            raise _TooLong
        lo, hi, s = slope_bounds(y[0], y[1], B, params)
        if not lo <= hi:  # (also at a trial step: then no verdict, which is safe)
            raise _NoSlope
        da, dz = plane_rates(y[0], y[1], s, params)
        return [direction * da, direction * dz]

    def wall(t, y):  # alpha' >= 0 for every |s| <= B above it
        return y[1] - kap * B * math.cos(y[0])

    def fall(t, y):
        return FALL_THRESHOLD - y[0]

    def other_fall(t, y):
        return y[0] + FALL_THRESHOLD

    events = [wall, other_fall] if direction > 0 else [fall]
    for ev in events:
        ev.terminal = True
    try:
        sol = solve_ivp(rhs, (0.0, t_max), [alpha0, z0], method="LSODA", rtol=1e-10,
                        atol=1e-12, events=events, dense_output=True)
    except _TooLong:
        return None, "more than %d evaluations" % MAX_CALLS
    except _NoSlope:
        return None, "no admissible slope on the way"
    if sol.status != 1 or not sol.t_events[0].size:
        return None, ("no wall" if direction > 0 else "no fall line") + " within %g s" % t_max
    t_end = float(sol.t_events[0][0])
    tt = np.linspace(0.0, t_end, CHECK_POINTS)
    y = sol.sol(tt)
    return y, ""


def barrier_curve(alpha0: float, z0: float, B: float, params: Optional[model.Params] = None,
                  tol: float = 1e-2, t_max: float = CURVE_TIME) -> BarrierCurve:
    """Trace the barrier curve through (alpha0, z0) (alpha0 > 0) and check it.

    The curve is the path of the plane system under the steering ``s_lo`` of
    :func:`slope_bounds` (it moves along the curve, towards upright); traced
    forwards in time to the *wall* ``z = c v B cos(alpha)`` (above which
    ``alpha' >= 0`` for every steering) and backwards in time to the fall line
    ``alpha = pi/2 - 1e-3``. It is a barrier when, at every checked point,
    the admissible slopes are not empty and the curve keeps out of the
    upright box ``|alpha| < tol, |z| <= (p + c v) tol``.
    """
    import numpy as np

    params = params or model.Params()
    left, why = _trace(alpha0, z0, B, params, +1.0, t_max)
    if left is None:
        return BarrierCurve(False, why)
    right, why = _trace(alpha0, z0, B, params, -1.0, t_max)
    if right is None:
        return BarrierCurve(False, why)
    a = np.concatenate([left[0][::-1], right[0][1:]])
    z = np.concatenate([left[1][::-1], right[1][1:]])
    if np.any(np.diff(a) <= 0.0):
        return BarrierCurve(False, "not a graph over alpha")
    for ai, zi in zip(a, z):
        lo, hi, _ = slope_bounds(float(ai), float(zi), B, params)
        if not lo <= hi:
            return BarrierCurve(False, "no admissible slope at alpha = %.4g rad" % ai)
    upright = np.abs(a) < tol
    z_box = (params.p + params.c * params.v) * tol
    if np.any(upright & (z <= z_box)) or (a[0] < tol and not np.any(upright)
                                          and np.interp(0.0, a, z) <= z_box):
        return BarrierCurve(False, "the curve holds upright states")
    return BarrierCurve(True, "wall at %.2f deg" % math.degrees(a[0]), a, z)


def barrier(x0, B: float, params: Optional[model.Params] = None, tol: float = 1e-2) -> str:
    """``"barrier: ..."`` if the barrier curve under the point proves a fall, else ``''``.

    Parameters
    ----------
    x0 : sequence of 4 floats
        (beta0, psi_beta0, alpha0, psi_alpha0), (rad, 1/m, rad, rad/s).
    B : float
        The bound on ``|psi_beta|``, 1/m.
    params : moto_cosim.model.Params or None
    tol : float
        The convergence tolerance (a point with ``|alpha0|`` < tol is never ruled out).
    """
    params = params or model.Params()
    if mirrored_state(x0, B, tol) is None:
        return ""
    a, z = plane_coordinates(x0, params)
    curve = barrier_curve(a, z - Z_MARGIN, B, params, tol)
    if not curve.ok:
        return ""
    return "barrier: z0 = %.4g m rad/s above the curve (%s)" % (z, curve.reason)
