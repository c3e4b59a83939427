"""Design time: every controller gain of the thesis, computed from the model.

This module computes, from :mod:`moto_cosim.model` and the motorcycle
constants, the gains of chapters 3 to 5 of Yuan (2007):

* pole placement (3.4)-(3.7) for ``u = -K x`` (:func:`place_state_feedback`);
* full-order observers (3.11)-(3.14) (:func:`place_observer`);
* the robust H-infinity state feedback ``u = +K x`` from LMI (4.25), solved
  with cvxpy, with a certificate computed in numpy (:func:`design_hinf`);
* the forwarding (nested saturation) design of section 5.3.3, whose
  linearizations F2, G2, F3, G3 are derived by differentiating the model's
  transformed dynamics (:func:`design_forwarding`).

:func:`all_designs` collects everything as the JSON object printed by
``moto-cosim design --json``. numpy, python-control and cvxpy are used here
only: the FMUs receive plain numbers.

Thesis numbers that are wrong, and what moto_cosim uses instead
---------------------------------------------------------------
Checked numerically with p = 0.6, c = 0.5, b = 1.2, v = 10, g = 9.8 (the
reading notes ``shared/seed/ERRATA.md`` are cited as ERRATA n).

1. (4.11) prints B1 = (0, 0, 0, c v/p)'. We use B1 = (0, 1, 0, c v/p)' of
   (2.5), as the Appendix C code and every number of chapter 4 do (ERRATA 1).
2. Section 4.4 sets rho^2 = 2; the Appendix C code uses rho = 0.4. The
   printed Q, Y, epsilon satisfy LMI (4.25) with rho = 0.4 (largest
   eigenvalue -1.15e-3) and violate it with rho^2 = 2 (largest eigenvalue
   +1.8e3). We use rho = 0.4 (ERRATA 3). With the uncertainty structure
   (4.17) the LMI has no solution at all for rho > 0.4534 (gamma = 10), so
   rho^2 = 2 is not only inconsistent with the printed solution but
   infeasible.
3. (4.26) prints K = Q^-1 Y, which has no meaning for Y of size 1 x 4;
   (4.22) and Appendix C give K = Y Q^-1, which we use. (4.13) calls K
   "R^2 x R^8"; it is 1 x 4. The chapter 4 gain acts as u = +K x (ERRATA 2).
4. (4.27) K = (189.1086, -228.9145, -220.8756, -55.8949) is computed from
   the unrounded Q, Y: the printed 4-decimal Q, Y give Y Q^-1 =
   (188.23, -227.74, -219.85, -55.63). MATLAB's ``feasp`` returns the first
   feasible point it meets, so neither is reproducible by another solver;
   our gain comes from a stated objective (see :func:`design_hinf`) and is
   (194.2, -220.0, -224.3, -52.3) with the default bound.
5. The observer gains (3.13), (3.14) are one of many gains that place the
   poles of a two-output system (ERRATA 4): ``control.place`` returns other
   entries. Both the printed gains and ours place the requested poles
   (the printed (3.14), rounded to 1 decimal, to within 0.2 %).
6. F3 of design step 3 prints entry (2, 4) as 0; the derivation gives
   -2.4 + 0.12 * 14.99 = -0.6007 (F3 = [[0, 10, 0, 0], [0, F2 - G2 k2]]),
   ERRATA 8.
7. The printed k3 = -(19.59, 3.96, 10.01, 2.46) does not place the poles of
   F3 + G3 k3 at (-2, -4, -6, -8): with the derived F3 one eigenvalue is
   +0.72 (+0.63 with the printed F3). The gain that does, with v2 = +k3 xi3,
   is k3 = (19.5918, 3.9575, -10.0122, -2.4749), which we use (ERRATA 8).
8. k2 = -(58.38, 6.12, 14.99) is the output of ``place(F2, G2, P1)``; it
   places the poles of F2 - G2 k2 and so enters as v1 = -k2 xi2, not as
   the printed v1 = k2 xi2 (ERRATA 7). Our k2 agrees to 2 decimals.
9. (5.25), (5.27) and (5.28) are used in their corrected form, see
   :func:`moto_cosim.model.forwarding_input` (ERRATA 5, 6).
"""

from __future__ import annotations

import copy
import functools
import math
import warnings
from dataclasses import dataclass, replace
from typing import Tuple

import numpy as np

from . import model
from .errors import DesignError
from .norms import hinf_norm

__all__ = [
    "POLES_SET1",
    "POLES_SET2",
    "OBSERVER_POLES_SET1",
    "OBSERVER_POLES_SET2",
    "C_MEASURED",
    "HINF_U_MAX",
    "DesignError",
    "HinfDesign",
    "ForwardingDesign",
    "linear_matrices",
    "place_state_feedback",
    "place_observer",
    "uncertainty_matrix",
    "lmi_matrix",
    "hinf_norm",
    "design_hinf",
    "transformed_linearization",
    "design_forwarding",
    "all_designs",
]

#: Closed-loop poles of state feedback, set 1 (3.4).
POLES_SET1 = (-10 + 4j, -10 - 4j, -20, -5)
#: Closed-loop poles of state feedback, set 2 (3.5).
POLES_SET2 = (-20 + 4j, -20 - 4j, -4, -1)
#: Observer poles, set 1 (3.11).
OBSERVER_POLES_SET1 = (-40 + 8j, -40 - 8j, -8, -2)
#: Observer poles, set 2 (3.12).
OBSERVER_POLES_SET2 = (-80 + 16j, -80 - 16j, -16, -4)
#: Output matrix (3.8): the measurements are beta and alpha.
C_MEASURED = np.zeros((2, 4))
C_MEASURED[0, model.MEASURED[0]] = 1.0
C_MEASURED[1, model.MEASURED[1]] = 1.0
C_MEASURED.setflags(write=False)

#: Default bound on the steering input on the invariant ellipsoid of the
#: H-infinity design, 1/(m s) (see :func:`design_hinf`).
HINF_U_MAX = 18.0

_N = 4  # states


# ---------------------------------------------------------------- helpers


def _params(params):
    if params is None:
        return model.Params()
    if not isinstance(params, model.Params):
        raise TypeError(
            "params must be a moto_cosim.model.Params, got %s" % type(params).__name__
        )
    return params


def _positive(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError("%s must be a real number, got %r" % (name, value)) from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError("%s must be a positive finite number, got %r" % (name, value))
    return value


def _finite(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError("%s must be a real number, got %r" % (name, value)) from None
    if not math.isfinite(value):
        raise ValueError("%s must be finite, got %r" % (name, value))
    return value


def _poles(name, poles, n, max_multiplicity):
    """Validate a set of ``n`` poles: finite, closed under conjugation."""
    try:
        p = np.asarray(poles, dtype=complex).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError("%s must be a sequence of numbers, got %r" % (name, poles)) from None
    if p.size != n:
        raise ValueError("%s must have %d poles, got %d" % (name, n, p.size))
    if not np.all(np.isfinite(p)):
        raise ValueError("%s must be finite, got %r" % (name, tuple(p)))
    scale = max(1.0, float(np.max(np.abs(p))))
    tol = 1e-12 * scale
    for q in p:
        if abs(q.imag) > tol and np.min(np.abs(p - q.conjugate())) > tol:
            raise ValueError(
                "%s must be closed under complex conjugation: %r has no conjugate"
                % (name, q)
            )
        if np.count_nonzero(np.abs(p - q) <= tol) > max_multiplicity:
            raise ValueError(
                "%s: pole %r is repeated more than %d time(s), which pole "
                "placement with %d input(s) cannot do"
                % (name, q, max_multiplicity, max_multiplicity)
            )
    return p


def _sorted(poles):
    """Poles sorted by real part, then imaginary part."""
    p = np.asarray(poles, dtype=complex).reshape(-1)
    return p[np.lexsort((p.imag, p.real))]


def _pairs(poles):
    """Poles as a list of [re, im] pairs (the JSON form), sorted."""
    return [[float(q.real), float(q.imag)] for q in _sorted(poles)]


def _frozen(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _jacobian(fun, x0, h=1e-4):
    """Jacobian of ``fun`` (R^n -> R^m) at ``x0`` by 4th-order central differences."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = h
        f = [np.asarray(fun(x0 + k * e), dtype=float) for k in (2, 1, -1, -2)]
        cols.append((-f[0] + 8.0 * f[1] - 8.0 * f[2] + f[3]) / (12.0 * h))
    return np.column_stack(cols)


def _place(A, B, poles):
    import control

    return np.asarray(control.place(A, B, poles), dtype=float)


# ---------------------------------------------------------------- chapter 3


def linear_matrices(params=None, dv=0.0) -> Tuple[np.ndarray, np.ndarray]:
    """The linearization (2.5) of the reduced model at the upright equilibrium.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).
    dv : float
        Speed deviation, m/s: the linearization at speed ``v + dv``.

    Returns
    -------
    A : ndarray, shape (4, 4)
        State matrix, d f / d x at x = 0, u = 0.
    B : ndarray, shape (4, 1)
        Input matrix (0, 1, 0, c (v + dv) / p)'.
    """
    params = _params(params)
    dv = _finite("dv", dv)
    if not params.v + dv > 0.0:
        raise ValueError("dv must keep the speed v + dv > 0, got dv = %r" % dv)
    A, B = model.linearize(params, dv)
    return np.array(A, dtype=float), np.array(B, dtype=float).reshape(_N, 1)


def place_state_feedback(params=None, poles=POLES_SET2) -> np.ndarray:
    """State-feedback gain by pole placement, chapter 3 convention ``u = -K x``.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).
    poles : sequence of 4 complex
        Desired eigenvalues of ``A - B K``, closed under conjugation,
        each at most once (single input). Default: set 2 (3.5).

    Returns
    -------
    K : ndarray, shape (4,)
        The gain; with the thesis's constants (3.6) for :data:`POLES_SET1`
        and (3.7) for :data:`POLES_SET2`.
    """
    p = _poles("poles", poles, _N, 1)
    A, B = linear_matrices(params)
    return _place(A, B, p).reshape(_N)


def place_observer(params=None, poles=OBSERVER_POLES_SET2) -> np.ndarray:
    """Full-order observer gain (3.10): the eigenvalues of ``A - Ke C`` are ``poles``.

    ``C`` is :data:`C_MEASURED` (beta and alpha are measured). The gain is
    ``place(A', C', poles)'``; with two outputs it is not unique (ERRATA 4),
    so it differs entry by entry from the printed (3.13), (3.14) while
    placing the same poles.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).
    poles : sequence of 4 complex
        Desired observer poles, closed under conjugation, each at most twice.
        Default: set 2 (3.12).

    Returns
    -------
    Ke : ndarray, shape (4, 2)
        Observer gain for ``xhat' = A xhat + B u + Ke (y - C xhat)``.
    """
    p = _poles("poles", poles, _N, C_MEASURED.shape[0])
    A, _ = linear_matrices(params)
    return _place(A.T, C_MEASURED.T, p).T


# ---------------------------------------------------------------- chapter 4


def uncertainty_matrix(params=None) -> np.ndarray:
    """The uncertainty structure H of (4.17), shape (4, 5).

    ``H = [dA/dv, dB/dv]`` at the nominal speed: the first-order sensitivity
    of the linearization (2.5) to the speed, so that the speed deviation
    enters as ``dA + dB K = H F [I; K]`` with ``F = dv I5`` (the parasitic
    term ``dv^2/p`` of (4.12) dropped, as in section 4.3). It is computed by
    a central difference of :func:`moto_cosim.model.linearize`, which is
    exact for its polynomial dependence on v; with the thesis's constants
    ``H = [[0, 1, 0, 0, 0], 0, 0, [0, 2 v/p, 0, 0, c/p]]``.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).

    Returns
    -------
    H : ndarray, shape (4, 5)
    """
    params = _params(params)
    dv = 0.5 * params.v
    Ap, Bp = linear_matrices(params, dv)
    Am, Bm = linear_matrices(params, -dv)
    return np.hstack([(Ap - Am) / (2.0 * dv), (Bp - Bm) / (2.0 * dv)])


def lmi_matrix(Q, Y, epsilon, A, B1, H, rho, gamma, bmat=None) -> np.ndarray:
    """The matrix of LMI (4.25), shape (13, 13); the LMI is ``M < 0``.

    ::

        M = [[A Q + Q A' + B1 Y + Y' B1' + B2 B2'/gamma^2 + eps rho^2 H H',
              Y', Q, Q],
             [Y, -eps, 0, 0],
             [Q, 0, -I4, 0],
             [Q, 0, 0, -eps I4]]

    with ``B2 = I4``. The same function builds the cvxpy constraint
    (``bmat=cvxpy.bmat``) and the numpy certificate (default ``np.block``).

    Parameters
    ----------
    Q : (4, 4) symmetric
        ``Q = P^-1``.
    Y : (1, 4)
        ``Y = K Q``.
    epsilon : float
        Scaling of the uncertainty bound (> 0).
    A : ndarray, shape (4, 4)
        Nominal state matrix.
    B1 : ndarray, shape (4, 1)
        Input matrix (2.5).
    H : ndarray, shape (4, 5)
        Uncertainty structure (4.17).
    rho : float
        Bound of the uncertainty, ``F' F <= rho^2 I``, m/s.
    gamma : float
        H-infinity bound from w to x.
    bmat : callable, optional
        Block-matrix constructor; ``np.block`` by default.

    Returns
    -------
    ndarray or cvxpy expression, shape (13, 13)
        Symmetric by construction when Q is.
    """
    if bmat is None:
        bmat = np.block
        Q = np.asarray(Q, dtype=float)
        Y = np.asarray(Y, dtype=float).reshape(1, _N)
        epsilon = float(epsilon)
    n = _N
    I = np.eye(n)
    Z14 = np.zeros((1, n))
    Znn = np.zeros((n, n))
    top = (
        A @ Q
        + Q @ A.T
        + B1 @ Y
        + Y.T @ B1.T
        + gamma ** -2 * I
        + (epsilon * rho ** 2) * (H @ H.T)
    )
    return bmat(
        [
            [top, Y.T, Q, Q],
            [Y, -epsilon * np.eye(1), Z14, Z14],
            [Q, Z14.T, -I, Znn],
            [Q, Z14.T, Znn, -epsilon * I],
        ]
    )


@dataclass(frozen=True)
class HinfDesign:
    """The robust H-infinity state feedback of chapter 4 and its certificate.

    Attributes
    ----------
    K : ndarray, shape (4,)
        Gain for ``u = +K x`` (chapter 4 convention), ``K = Y Q^-1``.
    Q : ndarray, shape (4, 4)
        ``P^-1``, symmetric positive definite.
    Y : ndarray, shape (4,)
        ``K Q``.
    epsilon : float
        The scalar of Proposition 4.2.6.
    rho : float
        Bound of the speed deviation |dv| <= rho, m/s.
    gamma : float
        Requested H-infinity bound from w to x.
    u_max : float
        Bound on |u| on the ellipsoid x' Q^-1 x <= 1, 1/(m s).
    speed : float
        Nominal speed of the design, m/s.
    H : ndarray, shape (4, 5)
        Uncertainty structure used.
    lmi_margin : float
        The optimal t of ``M <= -t I`` (solver's value).
    lmi_max_eig : float
        Largest eigenvalue of the LMI matrix (4.25) evaluated in numpy at the
        returned Q, Y, epsilon (< 0).
    closed_loop_poles : dict
        {dv: ndarray (4,) complex}: eigenvalues of ``A(v+dv) + B(v+dv) K``
        from :func:`moto_cosim.model.linearize`, for dv = -rho, 0, +rho.
    hinf_norm : float
        H-infinity norm of ``(A + B K, I, I, 0)`` at the nominal speed (< gamma).
    solver : str
        The cvxpy solver that produced Q, Y, epsilon.
    """

    K: np.ndarray
    Q: np.ndarray
    Y: np.ndarray
    epsilon: float
    rho: float
    gamma: float
    u_max: float
    speed: float
    H: np.ndarray
    lmi_margin: float
    lmi_max_eig: float
    closed_loop_poles: dict
    hinf_norm: float
    solver: str


_SOLVERS = ("CLARABEL", "SCS")


def design_hinf(
    params=None,
    rho=0.4,
    gamma=10.0,
    speed=None,
    uncertainty=None,
    u_max=HINF_U_MAX,
    solver=None,
) -> "HinfDesign":
    """Robust H-infinity state feedback ``u = +K x`` from LMI (4.25).

    Objective. A pure feasibility solve of (4.25) returns whatever feasible
    point the solver meets, with gains up to ~1e5 (ERRATA 3). We solve::

        maximize    t
        subject to  M(Q, Y, eps) <= -t I13                       (4.25)
                    [[u_max^2, Y], [Y', Q]] >= 0

    i.e. the largest margin of strict feasibility of (4.25), subject to the
    input bound ``|K x| <= u_max`` on the ellipsoid ``x' Q^-1 x <= 1`` (which
    is invariant for w = 0 and every admissible dv). The second constraint is
    ``K Q K' <= u_max^2`` and bounds the gain; it also makes Q > 0. The
    default ``u_max = 18`` 1/(m s) gives a gain of the size of the thesis's
    (4.27): K = (194.2, -220.0, -224.3, -52.3) against (189.1, -228.9,
    -220.9, -55.9), t = 0.0255. Larger u_max gives larger gains (u_max = 25:
    about (357, -379, -408, -94)) for little more margin (t stays below 0.029
    as u_max -> inf) and a worse-conditioned problem.

    With the thesis's constants and H, (4.25) is feasible only for
    rho <= 0.4534 m/s (gamma = 10) and gamma >= 4.576 (rho = 0.4), measured
    with u_max = 1000.

    The result is checked in numpy independently of the solver's status:
    the largest eigenvalue of (4.25) at the returned point must be < 0, the
    closed-loop poles of the linearization at v - rho, v, v + rho must lie
    in the open left half plane and the H-infinity norm of (A + B K, I, I, 0)
    must be < gamma; otherwise :class:`DesignError` is raised.

    Results are cached per arguments (the solve takes a few hundredths of a
    second with CLARABEL) and returned read-only.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).
    rho : float
        Bound of the speed deviation, |dv| <= rho, m/s (> 0). Default 0.4
        (Appendix C; ERRATA 3).
    gamma : float
        H-infinity bound from w to x (> 0). Default 10.
    speed : float, optional
        Nominal speed v of the design, m/s (> 0); default ``params.v``.
    uncertainty : array_like, shape (4, 5), optional
        The uncertainty structure H of ``dA + dB K = H F [I; K]``,
        ``F' F <= rho^2 I``; default :func:`uncertainty_matrix` at ``speed``.
    u_max : float
        Bound on |u| on the ellipsoid x' Q^-1 x <= 1, 1/(m s) (> 0).
    solver : {None, 'CLARABEL', 'SCS'}
        cvxpy solver; None tries CLARABEL and falls back to SCS.

    Returns
    -------
    HinfDesign

    Raises
    ------
    DesignError
        (a ValueError) when the LMI is infeasible or the certificate fails.
    """
    params = _params(params)
    rho = _positive("rho", rho)
    gamma = _positive("gamma", gamma)
    u_max = _positive("u_max", u_max)
    if speed is not None:
        params = replace(params, v=_positive("speed", speed))
    if uncertainty is None:
        H = uncertainty_matrix(params)
    else:
        try:
            H = np.array(uncertainty, dtype=float)
        except (TypeError, ValueError):
            raise TypeError("uncertainty must be a (4, 5) array of numbers") from None
        if H.shape != (_N, _N + 1):
            raise ValueError("uncertainty must have shape (4, 5), got %s" % (H.shape,))
        if not np.all(np.isfinite(H)):
            raise ValueError("uncertainty must be finite")
    if solver is not None and solver not in _SOLVERS:
        raise ValueError("solver must be one of %s or None, got %r" % (_SOLVERS, solver))
    key = tuple(map(tuple, H))
    return _design_hinf(params, rho, gamma, u_max, key, solver)


@functools.lru_cache(maxsize=32)
def _design_hinf(params, rho, gamma, u_max, H_key, solver):
    import cvxpy as cp

    H = np.array(H_key, dtype=float)
    A, B1 = linear_matrices(params)
    Q = cp.Variable((_N, _N), symmetric=True)
    Y = cp.Variable((1, _N))
    eps = cp.Variable()
    t = cp.Variable()
    M = lmi_matrix(Q, Y, eps, A, B1, H, rho, gamma, bmat=cp.bmat)
    M = 0.5 * (M + M.T)
    bound = cp.bmat([[np.array([[u_max ** 2]]), Y], [Y.T, Q]])
    bound = 0.5 * (bound + bound.T)
    problem = cp.Problem(
        cp.Maximize(t), [M << -t * np.eye(3 * _N + 1), bound >> 0]
    )
    failures = []
    used = None
    for name in (solver,) if solver else _SOLVERS:
        opts = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000} if name == "SCS" else {}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem.solve(solver=name, **opts)
        except cp.error.SolverError as exc:
            failures.append("%s: %s" % (name, exc))
            continue
        if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and Q.value is not None:
            used = name
            break
        failures.append("%s: status %s" % (name, problem.status))
    if used is None:
        raise DesignError(
            "LMI (4.25) could not be solved for rho=%g, gamma=%g, u_max=%g: %s"
            % (rho, gamma, u_max, "; ".join(failures))
        )
    margin = float(t.value)
    if margin <= 0.0:
        raise DesignError(
            "LMI (4.25) is infeasible for rho=%g, gamma=%g, u_max=%g "
            "(best margin t = %.3g <= 0)" % (rho, gamma, u_max, margin)
        )
    Qv = 0.5 * (Q.value + Q.value.T)
    Yv = np.asarray(Y.value, dtype=float).reshape(1, _N)
    ev = float(eps.value)
    K = np.linalg.solve(Qv.T, Yv.T).T.reshape(_N)  # Y Q^-1
    # certificate, in numpy, independent of the solver's status
    lmi_max = float(np.max(np.linalg.eigvalsh(lmi_matrix(Qv, Yv, ev, A, B1, H, rho, gamma))))
    poles = {}
    for dv in (-rho, 0.0, rho):
        Ad, Bd = linear_matrices(params, dv)
        p = _sorted(np.linalg.eigvals(Ad + Bd @ K.reshape(1, _N)))
        p.setflags(write=False)
        poles[dv] = p
    norm = hinf_norm(A + B1 @ K.reshape(1, _N), np.eye(_N), np.eye(_N))
    problems = []
    if not lmi_max < 0.0:
        problems.append("largest eigenvalue of (4.25) is %.3g >= 0" % lmi_max)
    for dv, p in poles.items():
        if not np.max(p.real) < 0.0:
            problems.append("closed loop at dv=%g has a pole %s" % (dv, p[-1]))
    if not norm < gamma:
        problems.append("H-infinity norm %.6g >= gamma %g" % (norm, gamma))
    if not np.all(np.linalg.eigvalsh(Qv) > 0.0):
        problems.append("Q is not positive definite")
    if problems:
        raise DesignError(
            "H-infinity design (solver %s) fails its certificate: %s" % (used, "; ".join(problems))
        )
    return HinfDesign(
        K=_frozen(K),
        Q=_frozen(Qv),
        Y=_frozen(Yv.reshape(_N)),
        epsilon=ev,
        rho=rho,
        gamma=gamma,
        u_max=u_max,
        speed=params.v,
        H=_frozen(H),
        lmi_margin=margin,
        lmi_max_eig=lmi_max,
        closed_loop_poles=poles,
        hinf_norm=float(norm),
        solver=used,
    )


# ---------------------------------------------------------------- chapter 5


def transformed_linearization(params=None) -> tuple:
    """Linearization at the origin of the transformed system (5.29).

    In the coordinates ``xi3 = (z2, z1, xi11, xi12) = T(x)`` of
    :func:`moto_cosim.model.forwarding_transform`, with the steering input
    ``u = forwarding_input(x, u2)`` (Lemma 5.3.1), the reduced model becomes
    ``xi3' = DT(x) f(x, u)``. Its Jacobian at the origin is obtained by
    differentiating the model's functions (4th-order central differences):
    ``A_xi = DT(0) df/dx DT(0)^-1`` and ``B_xi = DT(0) df/du2``.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).

    Returns
    -------
    A_xi : ndarray, shape (4, 4)
    B_xi : ndarray, shape (4,)
        With the thesis's constants ``A_xi = [[0, v, 0, 0],
        [0, -v/c, -g/(c v), 0], [0, 0, 0, 1], 0]``, ``B_xi = (0, p/(c v), 0, 1)``.
    """
    params = _params(params)
    x0 = np.zeros(_N)

    def closed(x, u2):
        u = model.forwarding_input(list(x), u2, params)
        return model.reduced_dynamics(0.0, list(x), u, params)

    DT = _jacobian(lambda x: model.forwarding_transform(list(x)), x0)
    Jx = _jacobian(lambda x: closed(x, 0.0), x0)
    Ju = _jacobian(lambda u: closed(x0, u[0]), np.zeros(1)).reshape(_N)
    A_xi = DT @ Jx @ np.linalg.inv(DT)
    B_xi = DT @ Ju
    return A_xi, B_xi


@dataclass(frozen=True)
class ForwardingDesign:
    """The forwarding design of section 5.3.3 (law (5.43), :func:`model.forwarding_control`).

    Attributes
    ----------
    L1, L2 : float
        Gains of design step 1, ``u2 = -L1 xi11 - L2 xi12 + v1`` (5.30).
    lambda1, lambda2 : float
        Saturation levels of (5.42).
    F2 : ndarray, shape (3, 3)
        Jacobian of the step-2 subsystem ``xi2 = (z1, xi11, xi12)`` with
        the step-1 law, at the origin.
    G2 : ndarray, shape (3,)
        Its derivative with respect to v1.
    k2 : ndarray, shape (3,)
        ``place(F2, G2, poles2)``: eig(F2 - G2 k2) = poles2; applied as
        ``v1 = -k2 xi2 + v2`` (ERRATA 7).
    F3 : ndarray, shape (4, 4)
        Jacobian of the whole system ``xi3 = (z2, z1, xi11, xi12)`` with the
        step-2 law, at the origin.
    G3 : ndarray, shape (4,)
        Its derivative with respect to v2.
    k3 : ndarray, shape (4,)
        eig(F3 + G3 k3) = poles3; applied as ``v2 = +k3 xi3`` (ERRATA 8).
    closed_loop_poles : ndarray, shape (4,) complex
        eig(F3 + G3 k3), the predicted poles of the linearized closed loop.
    """

    L1: float
    L2: float
    lambda1: float
    lambda2: float
    F2: np.ndarray
    G2: np.ndarray
    k2: np.ndarray
    F3: np.ndarray
    G3: np.ndarray
    k3: np.ndarray
    closed_loop_poles: np.ndarray


def design_forwarding(
    params=None,
    L1=10.0,
    L2=20.0,
    lambda1=10.0,
    lambda2=5.0,
    poles2=(-4, -6, -8),
    poles3=(-2, -4, -6, -8),
) -> "ForwardingDesign":
    """Gains k2, k3 of the forwarding controller (5.43), section 5.3.3.

    The linearization of the transformed system (:func:`transformed_linearization`)
    is closed step by step exactly as the law
    :func:`moto_cosim.model.forwarding_control` does (saturations inactive
    at the origin):

    * step 1: ``u2 = -L1 xi11 - L2 xi12 + v1`` gives ``A1 = A_xi - B_xi (0, 0, L1, L2)``;
      ``F2 = A1[1:, 1:]``, ``G2 = B_xi[1:]`` (the z2 column of A1[1:] must
      vanish: the upper-triangular structure of (5.24));
    * step 2: ``k2 = place(F2, G2, poles2)``, ``v1 = -k2 xi2 + v2`` gives
      ``F3 = A1 - B_xi (0, k2)``, ``G3 = B_xi``;
    * step 3: ``k3 = -place(F3, G3, poles3)``, ``v2 = +k3 xi3``.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).
    L1, L2 : float
        Step-1 gains (> 0, with L2^2 > 4 L1 as Lemma 5.3.2 requires).
    lambda1, lambda2 : float
        Saturation levels (> 0); they do not change the linearization.
    poles2 : sequence of 3 complex
        Poles of F2 - G2 k2 (P1 of the thesis).
    poles3 : sequence of 4 complex
        Poles of F3 + G3 k3 (P2 of the thesis).

    Returns
    -------
    ForwardingDesign
    """
    params = _params(params)
    L1 = _positive("L1", L1)
    L2 = _positive("L2", L2)
    if not L2 * L2 > 4.0 * L1:
        raise ValueError(
            "L2 must satisfy L2^2 > 4 L1 (Lemma 5.3.2), got L1=%g, L2=%g" % (L1, L2)
        )
    lambda1 = _positive("lambda1", lambda1)
    lambda2 = _positive("lambda2", lambda2)
    p2 = _poles("poles2", poles2, 3, 1)
    p3 = _poles("poles3", poles3, 4, 1)
    A_xi, B_xi = transformed_linearization(params)
    scale = max(1.0, float(np.max(np.abs(A_xi))))
    if abs(A_xi[0, 0]) > 1e-8 * scale or np.max(np.abs(A_xi[1:, 0])) > 1e-8 * scale:
        raise DesignError(
            "the transformed system is not in the forwarding form (5.24): "
            "z2 enters the other equations (column %s)" % (A_xi[:, 0],)
        )
    A1 = A_xi - np.outer(B_xi, [0.0, 0.0, L1, L2])
    F2 = A1[1:, 1:]
    G2 = B_xi[1:]
    k2 = _place(F2, G2.reshape(3, 1), p2).reshape(3)
    F3 = A1 - np.outer(B_xi, np.concatenate([[0.0], k2]))
    G3 = B_xi.copy()
    k3 = -_place(F3, G3.reshape(4, 1), p3).reshape(4)
    cl = _sorted(np.linalg.eigvals(F3 + np.outer(G3, k3)))
    cl.setflags(write=False)
    return ForwardingDesign(
        L1=L1,
        L2=L2,
        lambda1=lambda1,
        lambda2=lambda2,
        F2=_frozen(F2),
        G2=_frozen(G2),
        k2=_frozen(k2),
        F3=_frozen(F3),
        G3=_frozen(G3),
        k3=_frozen(k3),
        closed_loop_poles=cl,
    )


# ---------------------------------------------------------------- everything


def _matrix(a):
    return np.asarray(a, dtype=float).tolist()


@functools.lru_cache(maxsize=16)
def _all_designs(params):
    A, B = linear_matrices(params)
    out = {"params": params.as_dict(), "A": _matrix(A), "B": _matrix(B)}
    out["pole_placement"] = {
        name: {"poles": _pairs(poles), "K": _matrix(place_state_feedback(params, poles))}
        for name, poles in (("set1", POLES_SET1), ("set2", POLES_SET2))
    }
    out["observer"] = {
        name: {"poles": _pairs(poles), "Ke": _matrix(place_observer(params, poles))}
        for name, poles in (("set1", OBSERVER_POLES_SET1), ("set2", OBSERVER_POLES_SET2))
    }
    h = design_hinf(params)
    out["hinf"] = {
        "rho": h.rho,
        "gamma": h.gamma,
        "K": _matrix(h.K),
        "lmi_max_eig": h.lmi_max_eig,
        "hinf_norm": h.hinf_norm,
        "closed_loop_poles": {repr(float(dv)): _pairs(p) for dv, p in h.closed_loop_poles.items()},
        "Q": _matrix(h.Q),
        "Y": _matrix(h.Y),
        "epsilon": h.epsilon,
        "u_max": h.u_max,
        "lmi_margin": h.lmi_margin,
        "solver": h.solver,
    }
    f = design_forwarding(params)
    out["forwarding"] = {
        "L1": f.L1,
        "L2": f.L2,
        "lambda1": f.lambda1,
        "lambda2": f.lambda2,
        "F2": _matrix(f.F2),
        "G2": _matrix(f.G2),
        "k2": _matrix(f.k2),
        "F3": _matrix(f.F3),
        "G3": _matrix(f.G3),
        "k3": _matrix(f.k3),
        "closed_loop_poles": _pairs(f.closed_loop_poles),
    }
    return out


def all_designs(params=None) -> dict:
    """Every design of the thesis as one JSON-ready ``dict``.

    Keys: ``params`` {p, c, b, v, g}; ``A`` (4 x 4) and ``B`` (4 x 1) of (2.5);
    ``pole_placement`` {set1, set2: {poles, K}} for ``u = -K x``;
    ``observer`` {set1, set2: {poles, Ke}}; ``hinf`` {rho, gamma, K,
    lmi_max_eig, hinf_norm, closed_loop_poles {"dv": poles}, Q, Y, epsilon,
    u_max, lmi_margin, solver} for ``u = +K x``; ``forwarding`` {L1, L2,
    lambda1, lambda2, F2, G2, k2, F3, G3, k3, closed_loop_poles}. Poles are
    lists of [re, im] pairs, sorted by real then imaginary part. Matrices are
    lists of rows, vectors lists of numbers.

    The result is cached per ``params``; each call returns a fresh copy.

    Parameters
    ----------
    params : Params, optional
        Motorcycle constants (default ``Params()``).

    Returns
    -------
    dict
    """
    return copy.deepcopy(_all_designs(_params(params)))
