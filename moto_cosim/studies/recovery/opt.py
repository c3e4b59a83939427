"""Trajectory optimisation of a recovery and its proof by re-simulation.

The question of :mod:`moto_cosim.recovery` for one initial state ``x0`` of the
reduced plant (2.2): is there *any* steering input that brings the motorcycle
upright and to rest (``max_i |x_i(t_stop)| < tol``) without a fall and with
``|psi_beta| <= psi_beta_max``? This module answers it constructively:

1. **Optimisation** (:func:`solve`): direct multiple shooting with casadi and
   IPOPT on the knot grid :func:`knot_times` (fine steps first, where the
   motorcycle is caught, coarse steps after), piecewise-constant input
   ``U_k`` on ``[t_k, t_k+1)``, the state at the knots ``X_k`` as unknowns,
   each interval integrated by RK4 with a few substeps of
   :func:`casadi_dynamics` -- the symbolic copy of
   :func:`moto_cosim.model.reduced_dynamics` (the same equations, tested equal
   to it to 1e-12). Bounds: ``|alpha| <= pi/2 - fall margin``, ``|psi_beta| <=
   psi_beta_max`` (a margin below it), ``|u| <= u_max``; terminal box
   ``|x_i(T)| <= terminal_box``. Cost: ``sum h_k (x_k' Q x_k + r u_k^2)``.
2. **Proof** (:func:`resimulate`): the input is re-simulated on the
   continuous plant: on ``[0, T)`` the law ``u(t) = U_k - K (x - x_ref(t))``
   (the optimised input plus a tracking correction with the pole set 2 gain
   ``K``; ``x_ref`` is the cubic Hermite interpolant of the knots) by
   ``solve_ivp`` interval by interval (rtol 1e-10, atol 1e-12), then on
   ``[T, t_stop]`` the linear state feedback ``u = -K x`` by
   :func:`moto_cosim.reference.simulate_continuous`. The run is classified as
   a sweep classifies one (:func:`moto_cosim.sweep.classify`), and a crossing
   of ``|psi_beta| = psi_beta_max`` (an event of the solver) ends it as
   ``diverged`` (as does ``|psi_alpha| = 1e3`` rad/s, the plant's bound). An input is
   an input: only the re-simulation counts.

State order and units are those of :mod:`moto_cosim.model`:
``x = (beta, psi_beta, alpha, psi_alpha)`` in (rad, 1/m, rad, rad/s),
``u`` in 1/(m s), time in s.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from moto_cosim import model
from moto_cosim.errors import RecoveryError
from moto_cosim.outcomes import FALL_THRESHOLD

__all__ = [
    'Settings',
    'FINE_GRID',
    'OptResult',
    'casadi_dynamics',
    'knot_times',
    'Problem',
    'build_problem',
    'default_guess',
    'guess_from_trajectory',
    'solve',
]


@dataclass(frozen=True)
class Settings:
    """The optimiser's settings (all written into ``summary.json``).

    Parameters
    ----------
    fine_step, fine_until : float
        Knot spacing (s) of the first part of the horizon and where it ends
        (s); ``fine_until`` must be a whole multiple of ``fine_step``.
    coarse_step, horizon : float
        Knot spacing (s) from ``fine_until`` to the horizon ``T`` (s);
        ``T - fine_until`` a whole multiple of ``coarse_step``.
    fine_substeps, coarse_substeps : int
        RK4 substeps per interval in the optimiser's model.
    terminal_box : float
        ``|x_i(T)| <= terminal_box`` (state units), where the linear feedback
        takes over.
    u_max : float
        ``|u| <= u_max``, 1/(m s).
    psi_beta_margin : float
        The optimiser keeps ``|psi_beta| <= psi_beta_max (1 - margin)`` so
        that the tracking correction of the re-simulation stays inside the
        limit.
    alpha_margin : float
        The optimiser keeps ``|alpha| <= FALL_THRESHOLD - alpha_margin``, rad.
    psi_alpha_max, beta_max : float
        Box on the roll rate (rad/s) and yaw (rad) of the optimiser.
    q_weights : tuple of 4 floats
        Diagonal of Q (state cost).
    r_weight : float
        Input cost weight.
    max_iter : int
        IPOPT iteration limit per solve.
    ipopt_tol : float
        IPOPT's tolerance.
    """

    fine_step: float = 0.02
    fine_until: float = 2.0
    coarse_step: float = 0.1
    horizon: float = 10.0
    fine_substeps: int = 2
    coarse_substeps: int = 5
    terminal_box: float = 0.02
    u_max: float = 1000.0
    psi_beta_margin: float = 0.01
    alpha_margin: float = 0.02
    psi_alpha_max: float = 500.0
    beta_max: float = 50.0
    q_weights: tuple = (1.0, 1.0, 1.0, 0.1)
    r_weight: float = 1e-3
    max_iter: int = 200
    ipopt_tol: float = 1e-8

    def as_dict(self) -> dict:
        """The settings as a JSON-able dict (units in the key names' docs above)."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in self.__dict__.items()}


#: The finer knot grid of the recovery study's neighbour pass (changes to :class:`Settings`):
#: 0.005 s knots for the first second, where the paths of the no-limit case roll through
#: upright within ~0.06 s.
FINE_GRID = {"fine_step": 0.005, "fine_until": 1.0}


@dataclass
class OptResult:
    """One IPOPT solve.

    Attributes
    ----------
    success : bool
        IPOPT reported a (locally) optimal point (``Solve_Succeeded`` or
        ``Solved_To_Acceptable_Level``).
    status : str
        IPOPT's return status.
    iterations : int
        IPOPT iterations.
    cost : float
        The objective at the returned point.
    t : ndarray, shape (N+1,)
        Knot times, s.
    X : ndarray, shape (N+1, 4)
        States at the knots.
    U : ndarray, shape (N,)
        Input on each interval, 1/(m s).
    """

    success: bool
    status: str
    iterations: int
    cost: float
    t: np.ndarray
    X: np.ndarray
    U: np.ndarray


def casadi_dynamics(x, u, params: model.Params):
    """The reduced model (2.2) at the nominal speed as a casadi expression.

    The same equations as :func:`moto_cosim.model.reduced_dynamics` without
    disturbance (``dv = 0``, ``w = 0``), written with casadi's functions so that
    IPOPT gets exact derivatives.

    Parameters
    ----------
    x : casadi SX/MX/DM, shape (4, 1)
        (beta, psi_beta, alpha, psi_alpha) in (rad, 1/m, rad, rad/s).
    u : casadi scalar
        Steering input, 1/(m s).
    params : moto_cosim.model.Params

    Returns
    -------
    casadi expression, shape (4, 1)
        d/dt (beta, psi_beta, alpha, psi_alpha).
    """
    import casadi as ca

    p, c, v, g = params.p, params.c, params.v, params.g
    psi_b, alpha, psi_a = x[1], x[2], x[3]
    sa = ca.sin(alpha)
    co = ca.cos(alpha)
    dpsi_a = (g * sa + (1.0 + p * psi_b * sa) * co * psi_b * v * v + c * co * v * u) / p
    return ca.vertcat(psi_b * v, u, psi_a, dpsi_a)


def _whole(span, step, what):
    n = span / step
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise RecoveryError("%s must be a whole multiple of its step, got %r s / %r s"
                            % (what, span, step))
    return k


def knot_times(settings: Settings) -> np.ndarray:
    """The knots ``t_k`` of the optimiser, s, shape (N+1,).

    ``t_k = k h1`` for ``k <= n1`` and ``t_k = n1 h1 + (k - n1) h2`` after, with
    ``h1 = fine_step``, ``n1 h1 = fine_until``, ``h2 = coarse_step``, the last
    knot the horizon (each computed from its index, never accumulated).
    """
    s = settings
    n1 = _whole(s.fine_until, s.fine_step, "fine_until")
    n2 = _whole(s.horizon - s.fine_until, s.coarse_step, "horizon - fine_until")
    fine = np.arange(n1 + 1) * s.fine_step
    coarse = n1 * s.fine_step + np.arange(1, n2 + 1) * s.coarse_step
    return np.concatenate([fine, coarse])


@dataclass
class Problem:
    """A built NLP (casadi ``nlpsol``), reused for every point and both cases.

    Attributes
    ----------
    solver : casadi.Function
        IPOPT on the multiple-shooting NLP.
    t : ndarray, shape (N+1,)
        Knot times, s.
    settings : Settings
    params : moto_cosim.model.Params
    """

    solver: object
    t: np.ndarray
    settings: Settings
    params: model.Params

    @property
    def n(self) -> int:
        """Number of intervals N."""
        return len(self.t) - 1


def build_problem(params: Optional[model.Params] = None,
                  settings: Optional[Settings] = None) -> Problem:
    """Build the multiple-shooting NLP once (the bounds are given per solve).

    Parameters
    ----------
    params : moto_cosim.model.Params or None
        Motorcycle constants (default ``Params()``).
    settings : Settings or None
        Grid, weights and IPOPT options (default ``Settings()``).

    Returns
    -------
    Problem
    """
    import casadi as ca

    params = params or model.Params()
    s = settings or Settings()
    t = knot_times(s)
    n = len(t) - 1
    xs = ca.SX.sym("x", 4)
    us = ca.SX.sym("u")
    f = ca.Function("f", [xs, us], [casadi_dynamics(xs, us, params)])
    steps = np.diff(t)
    q = ca.DM(list(s.q_weights))
    X = [ca.SX.sym("X%d" % k, 4) for k in range(n + 1)]
    U = [ca.SX.sym("U%d" % k) for k in range(n)]
    shoot = {}  # (h, m) -> the interval's integration, a Function inlined at each node
    w, g, cost = [], [], 0
    for k in range(n):
        w += [X[k], U[k]]
        h = float(steps[k])
        m = s.fine_substeps if t[k] < s.fine_until - 1e-12 else s.coarse_substeps
        if (h, m) not in shoot:
            # model.rk4_step, the one integrator, built once per step length on symbols
            # (calling it on a node's symbols inlines the same operations, in C++)
            x_end = model.rk4_step(lambda tt, x: ca.vertsplit(f(ca.vertcat(*x), us)),
                                   0.0, ca.vertsplit(xs), h, m)
            shoot[(h, m)] = ca.Function("shoot", [xs, us], [ca.vertcat(*x_end)])
        g.append(shoot[(h, m)](X[k], U[k]) - X[k + 1])
        cost = cost + h * (ca.dot(q * X[k], X[k]) + s.r_weight * U[k] ** 2)
    w.append(X[n])
    nlp = {"x": ca.vertcat(*w), "f": cost, "g": ca.vertcat(*g)}
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": int(s.max_iter),
        "ipopt.tol": float(s.ipopt_tol),
        "ipopt.acceptable_tol": 1e-5,
        "ipopt.acceptable_iter": 10,
        "ipopt.mu_strategy": "adaptive",
    }
    solver = ca.nlpsol("recovery", "ipopt", nlp, opts)
    return Problem(solver=solver, t=t, settings=s, params=params)


def _pack(X, U):
    n = len(U)
    w = np.empty(5 * n + 4)
    for k in range(n):
        w[5 * k:5 * k + 4] = X[k]
        w[5 * k + 4] = U[k]
    w[5 * n:] = X[n]
    return w


def _unpack(w, n):
    w = np.asarray(w, dtype=float).ravel()
    X = np.empty((n + 1, 4))
    U = np.empty(n)
    for k in range(n):
        X[k] = w[5 * k:5 * k + 4]
        U[k] = w[5 * k + 4]
    X[n] = w[5 * n:]
    return X, U


def default_guess(problem: Problem, x0: Sequence[float], settle: float = 1.5) -> tuple:
    """A guess without a controller: the state decays linearly to 0 by ``settle`` s.

    Returns ``(X, U)`` with shapes (N+1, 4) and (N,); ``U`` is the slope of
    the guessed psi_beta.
    """
    t = problem.t
    ramp = np.clip(1.0 - t / settle, 0.0, 1.0)
    X = np.outer(ramp, np.asarray(x0, dtype=float))
    U = np.diff(X[:, 1]) / np.diff(t)
    return X, U


def guess_from_trajectory(problem: Problem, time, states, u) -> tuple:
    """A guess from a sampled trajectory (e.g. a controller's run).

    Parameters
    ----------
    problem : Problem
    time : array_like, shape (n,)
        Sample times, s (increasing, from 0).
    states : array_like, shape (n, 4)
    u : array_like, shape (n,)
        The input at the samples, 1/(m s).

    Returns
    -------
    X : ndarray, shape (N+1, 4)
        The states at the knots (linear interpolation; held after the last
        sample).
    U : ndarray, shape (N,)
        The input at each interval's midpoint, clipped to ``u_max``.
    """
    t = problem.t
    time = np.asarray(time, dtype=float)
    states = np.asarray(states, dtype=float)
    u = np.asarray(u, dtype=float)
    X = np.column_stack([np.interp(t, time, states[:, i]) for i in range(4)])
    mid = 0.5 * (t[:-1] + t[1:])
    umax = problem.settings.u_max
    U = np.clip(np.interp(mid, time, u), -umax, umax)
    return X, U


def _bounds(problem: Problem, x0, psi_beta_max):
    s = problem.settings
    n = problem.n
    pb = psi_beta_max * (1.0 - s.psi_beta_margin)
    amax = FALL_THRESHOLD - s.alpha_margin
    hi_x = np.array([s.beta_max, pb, amax, s.psi_alpha_max])
    lo = np.empty(5 * n + 4)
    hi = np.empty(5 * n + 4)
    for k in range(n):
        lo[5 * k:5 * k + 4] = -hi_x
        hi[5 * k:5 * k + 4] = hi_x
        lo[5 * k + 4] = -s.u_max
        hi[5 * k + 4] = s.u_max
    box = np.minimum(hi_x, s.terminal_box)
    lo[5 * n:] = -box
    hi[5 * n:] = box
    lo[0:4] = x0
    hi[0:4] = x0
    return lo, hi


@contextlib.contextmanager
def _signals_seen():
    """Record SIGINT and SIGTERM while IPOPT runs (casadi swallows the exception they raise).

    Yields a list that gets the signal numbers; the previous handlers still
    run (the command line's SIGTERM handler marks the run as terminated).
    """
    seen = []
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    previous = {}

    def handler(signum, frame):
        seen.append(signum)
        prev = previous.get(signum)
        if callable(prev):
            prev(signum, frame)
        raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, handler)
    try:
        yield seen
    finally:
        for sig, prev in previous.items():
            signal.signal(sig, prev)


def solve(problem: Problem, x0: Sequence[float], psi_beta_max: float, guess) -> OptResult:
    """Solve the recovery NLP from ``x0`` with the bound ``psi_beta_max``.

    Parameters
    ----------
    problem : Problem
        From :func:`build_problem`.
    x0 : sequence of 4 floats
        Initial state, (rad, 1/m, rad, rad/s).
    psi_beta_max : float
        Bound on ``|psi_beta|``, 1/m (> 0).
    guess : tuple (X, U)
        Initial guess, shapes (N+1, 4) and (N,) (:func:`default_guess`,
        :func:`guess_from_trajectory`); clipped into the bounds.

    Returns
    -------
    OptResult
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise RecoveryError("x0 must be 4 finite numbers, got %r" % (x0.tolist(),))
    if not (psi_beta_max > 0 and math.isfinite(psi_beta_max)):
        raise RecoveryError("psi_beta_max must be a positive finite number, got %r"
                            % (psi_beta_max,))
    lo, hi = _bounds(problem, x0, psi_beta_max)
    X, U = guess
    w0 = np.clip(_pack(np.asarray(X, float), np.asarray(U, float)), lo, hi)
    w0[0:4] = x0
    with _signals_seen() as seen:
        sol = problem.solver(x0=w0, lbx=lo, ubx=hi, lbg=0.0, ubg=0.0)
    stats = problem.solver.stats()
    status = str(stats.get("return_status", "unknown"))
    if seen or status == "User_Requested_Stop":  # casadi swallows a Ctrl-C inside IPOPT
        raise KeyboardInterrupt("IPOPT interrupted")
    Xo, Uo = _unpack(sol["x"], problem.n)
    return OptResult(
        success=status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
        status=status,
        iterations=int(stats.get("iter_count", -1)),
        cost=float(sol["f"]),
        t=problem.t.copy(),
        X=Xo,
        U=Uo,
    )


