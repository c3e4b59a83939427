"""Tests of moto_cosim.model: the linearization, the equilibrium, the parameters.

References are independent of the code under test: finite differences of the
nonlinear right-hand side, python-control's own linearization, and the
thesis's printed numbers.
"""

import math

import control
import numpy as np
import pytest

from moto_cosim import model

PARAM_SETS = [
    model.Params(),
    model.Params(p=0.8, c=0.3, b=1.0, v=4.0, g=9.81),
    model.Params(p=1.1, c=0.9, b=1.5, v=25.0, g=3.7),
]


def central_jacobian(fun, x0, h=1e-6):
    """Plain second-order central differences, column by column."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = h
        cols.append((np.asarray(fun(x0 + e)) - np.asarray(fun(x0 - e))) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("params", PARAM_SETS)
@pytest.mark.parametrize("dv", [0.0, -0.4, 1.5])
def test_linearize_matches_finite_differences(params, dv):
    A, B = model.linearize(params, dv)
    x0 = np.zeros(4)
    Jx = central_jacobian(lambda x: model.reduced_dynamics(0.0, x, 0.0, params, dv), x0)
    Ju = central_jacobian(lambda u: model.reduced_dynamics(0.0, x0, u[0], params, dv), [0.0])
    scale = max(1.0, np.max(np.abs(A)))
    np.testing.assert_allclose(np.array(A), Jx, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(np.array(B), Ju[:, 0], rtol=0, atol=1e-8)


@pytest.mark.parametrize("params", PARAM_SETS)
def test_linearize_matches_python_control(params):
    sys = control.nlsys(
        lambda t, x, u, prm: np.array(model.reduced_dynamics(t, x, u[0], params)),
        None,
        inputs=1,
        outputs=4,
        states=4,
        name="getz",
    )
    lin = sys.linearize(np.zeros(4), np.zeros(1))
    A, B = model.linearize(params)
    scale = max(1.0, np.max(np.abs(A)))
    np.testing.assert_allclose(lin.A, np.array(A), rtol=0, atol=1e-5 * scale)
    np.testing.assert_allclose(lin.B[:, 0], np.array(B), rtol=0, atol=1e-5)


def test_linearize_thesis_numbers():
    """(3.1): A(4, 2) = 166.7, A(4, 3) = 16.3, B(4) = 8.3 for the thesis's constants."""
    A, B = model.linearize(model.Params())
    assert A[0][1] == 10.0 and A[2][3] == 1.0
    assert round(A[3][1], 1) == 166.7
    assert round(A[3][2], 1) == 16.3
    assert round(B[3], 1) == 8.3
    assert B[1] == 1.0  # (2.5), not the (4.11) misprint (ERRATA 1)


@pytest.mark.parametrize("params", PARAM_SETS)
@pytest.mark.parametrize("dv", [0.0, 0.3])
def test_linear_dynamics_is_A_x_plus_B_u(params, dv):
    rng = np.random.default_rng(7)
    A, B = model.linearize(params, dv)
    for _ in range(5):
        x = rng.normal(size=4)
        u = rng.normal()
        w = rng.normal(size=4)
        ref = np.array(A) @ x + np.array(B) * u + w
        got = model.linear_dynamics(0.0, x, u, params, dv, w)
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("params", PARAM_SETS)
@pytest.mark.parametrize("dv", [0.0, -0.4, 2.0])
def test_upright_equilibrium(params, dv):
    assert model.reduced_dynamics(0.0, [0.0] * 4, 0.0, params, dv) == [0.0] * 4
    speed = params.v + dv
    full = model.full_dynamics(0.0, [3.0, -2.0, 0.0, 0.0, speed, 0.0, 0.0], 0.0, 0.0, params)
    assert full == [speed, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # it is unstable: the roll mode of the linearization is +sqrt(g/p)
    A, _ = model.linearize(params, dv)
    eig = np.sort(np.linalg.eigvals(np.array(A)).real)
    np.testing.assert_allclose(
        eig, [-math.sqrt(params.g / params.p), 0.0, 0.0, math.sqrt(params.g / params.p)],
        atol=1e-7,
    )


def test_a_small_tilt_falls():
    """Away from the equilibrium, a small roll angle grows (gravity)."""
    params = model.Params()
    d = model.reduced_dynamics(0.0, [0.0, 0.0, 0.01, 0.0], 0.0, params)
    assert d[3] == pytest.approx(params.g * math.sin(0.01) / params.p, rel=1e-14)


@pytest.mark.parametrize("name", ["p", "c", "b", "v"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_params_reject_nonpositive(name, value):
    with pytest.raises(ValueError, match=r"'%s'.*> 0" % name):
        model.Params(**{name: value})


@pytest.mark.parametrize("name", ["p", "c", "b", "v", "g"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_params_reject_nonfinite(name, value):
    with pytest.raises(ValueError, match=r"'%s'.*finite" % name):
        model.Params(**{name: value})


@pytest.mark.parametrize("name", ["p", "g"])
def test_params_reject_non_numbers(name):
    with pytest.raises(ValueError, match="'%s'" % name):
        model.Params(**{name: "heavy"})


def test_params_accept_and_convert():
    p = model.Params(p=1, c="0.5", g=0)
    assert (p.p, p.c, p.g) == (1.0, 0.5, 0.0)
    assert isinstance(p.p, float)
    assert p.as_dict() == {"p": 1.0, "c": 0.5, "b": 1.2, "v": 10.0, "g": 0.0}


@pytest.mark.parametrize("params", PARAM_SETS)
def test_forwarding_input_realizes_u2(params):
    """With u = forwarding_input(x, u2), d/dt tan(alpha) = xi12 and d/dt xi12 = u2 (5.29)."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = rng.uniform([-1, -0.5, -1.2, -3], [1, 0.5, 1.2, 3])
        u2 = rng.normal(scale=5.0)
        u = model.forwarding_input(list(x), u2, params)
        xdot = np.array(model.reduced_dynamics(0.0, list(x), u, params))
        h = 1e-6
        dxi = (
            np.array(model.forwarding_transform(list(x + h * xdot)))
            - np.array(model.forwarding_transform(list(x - h * xdot)))
        ) / (2 * h)
        xi = model.forwarding_transform(list(x))
        assert dxi[0] == pytest.approx(params.v * xi[1], rel=1e-7, abs=1e-7)
        assert dxi[2] == pytest.approx(xi[3], rel=1e-6, abs=1e-6)
        assert dxi[3] == pytest.approx(u2, rel=1e-5, abs=1e-5)
