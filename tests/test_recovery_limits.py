"""The recovery study, second round (issue 22): steering limits, proofs, conditions, Dask.

Each number is checked against an independent reference: the limits against
tan(delta)/b, the point sets against the sweep's generator, a tracker proof
against an independent integration of the same closed loop (another
integrator, the law written out here), the barrier against a brute-force
check of its condition and against simulations with steering profiles, a
Dask run against the serial run of the same points.
"""

import csv
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from moto_cosim import cli, model
from moto_cosim.outcomes import FALL_THRESHOLD
from moto_cosim.studies.recovery import conditions as recovery_conditions
from moto_cosim.studies.recovery import limits as recovery_limits
from moto_cosim.studies.recovery import opt as recovery_opt
from moto_cosim.studies.recovery import resim as recovery_resim
from moto_cosim.studies.recovery import point as recovery_point
from moto_cosim.studies.recovery import study as recovery
from moto_cosim.studies.recovery import track as recovery_track
from moto_cosim.studies.sweep import points as sweep_points

#: the recovery study (IPOPT, Dask): the study tier
pytestmark = pytest.mark.study

PARAMS = model.Params()


# ------------------------------------------------------------ the limits and their sets


@pytest.mark.parametrize("deg", [30, 45, 60])
def test_a_limit_is_the_steering_angle(deg):
    B = recovery_limits.psi_beta_max(str(deg), PARAMS)
    assert B == pytest.approx(math.tan(math.radians(deg)) / 1.2, rel=1e-15)
    # psi_beta = tan(phi) / b: the steering angle of the bound is the limit
    assert math.degrees(model.steer_angle(B, PARAMS)) == pytest.approx(deg, rel=1e-12)
    assert recovery_limits.steer_limit_deg(str(deg), PARAMS) == pytest.approx(deg, rel=1e-12)


def test_none_is_the_plants_bound_and_no_motorcycle():
    assert recovery_limits.psi_beta_max("none") == 1e3
    assert recovery_limits.steer_limit_deg("none") == pytest.approx(89.952, abs=1e-3)


def test_each_limit_draws_its_points_inside_it():
    free = np.array(recovery.study_points(300, 7, "none"))
    # the none set is the seed-7 set of the first round (the sweep's generator)
    want = sweep_points.make_points(
        tuple(math.radians(a) for a in sweep_points.parse_range("-85:85:2", "--alpha0")),
        sweep_points.parse_range("-10:10:2", "--psi-alpha0"), sweep_points.parse_range("-3:3:2", "--beta0"),
        sweep_points.parse_range("-5:5:2", "--psi-beta0"), random=300, seed=7)
    assert free.tolist() == np.array(want).tolist()
    for deg in (30, 45, 60):
        B = math.tan(math.radians(deg)) / 1.2
        pts = np.array(recovery.study_points(300, 7, str(deg)))
        box = recovery_limits.case_box(str(deg))
        assert box["psi_beta0"] == {"min": -B, "max": B, "unit": "1/m"}
        assert np.max(np.abs(pts[:, 1])) <= B
        assert np.max(np.abs(pts[:, 1])) > 0.98 * B  # the whole box is used
        assert np.array_equal(pts[:, [0, 2, 3]], free[:, [0, 2, 3]])


@pytest.mark.parametrize("text, want", [
    ("30,45,60", ("30", "45", "60")),
    (" 45 , none", ("45", "none")),
    ("22.5", ("22.5",)),
])
def test_parse_limits(text, want):
    assert recovery_limits.parse_limits(text) == want


@pytest.mark.parametrize("text, words", [
    ("", "at least one"), ("0", "outside (0, 90)"), ("90", "outside (0, 90)"),
    ("x", "'x' is not"), ("45,45", "45 is given twice"), ("nan", "outside"),
])
def test_cli_refuses_bad_limits(text, words, capsys, tmp_path):
    code = cli.main(["recovery", "--quiet", "--limits", text, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "--limits" in err and words in err
    assert not (tmp_path / "r").exists()


def test_cli_refuses_serial_with_a_scheduler(capsys, tmp_path):
    code = cli.main(["recovery", "--quiet", "--serial", "--scheduler", "tcp://127.0.0.1:1",
                     "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "exclude each other" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------ the proof: a TV-LQR tracker


# fixtures ``problem`` (the optimisation problem) and ``gain`` (pole set 2): conftest.py


def _closed_loop_independently(opt, tracker, K, x0, stop=20.0):
    """The tracker's closed loop integrated by Radau, the law written out here."""
    t, X, U = opt.t, opt.X, opt.U
    f = model.reduced_dynamics
    z = np.asarray(x0, dtype=float)
    peak = 0.0
    for k in range(len(U)):
        fa = np.array(f(0.0, X[k], U[k], PARAMS))
        fb = np.array(f(0.0, X[k + 1], U[k], PARAMS))
        h = t[k + 1] - t[k]

        def rhs(tt, x, k=k, fa=fa, fb=fb, h=h):
            s = (tt - t[k]) / h
            xr = ((2 * s**3 - 3 * s**2 + 1) * X[k] + (s**3 - 2 * s**2 + s) * h * fa
                  + (-2 * s**3 + 3 * s**2) * X[k + 1] + (s**3 - s**2) * h * fb)
            u = U[k] - float(np.dot(tracker(tt), x - xr))
            return f(tt, x, u, PARAMS)

        sol = solve_ivp(rhs, (t[k], t[k + 1]), z, method="Radau", rtol=1e-9, atol=1e-11)
        assert sol.success
        z = sol.y[:, -1]
        peak = max(peak, float(np.max(np.abs(sol.y[2]))))
    sol = solve_ivp(lambda tt, x: f(tt, x, -float(np.dot(K, x)), PARAMS), (t[-1], stop), z,
                    method="Radau", rtol=1e-9, atol=1e-11)
    return sol.y[:, -1], peak


def test_the_tracker_proves_point_83_of_the_no_limit_set(problem, gain):
    """Point 83 of the seed-7 set fell with the fixed pole-set-2 tracker (first round)."""
    x0 = recovery.study_points(300, 7, "none")[83]
    opt = recovery_opt.solve(problem, x0, 1e3, recovery_opt.default_guess(problem, x0, 0.5))
    assert opt.success
    fixed = recovery_resim.resimulate(opt, x0, gain, 1e3)
    assert fixed.outcome == "fell"
    tracker = recovery_track.design_tracker(opt.t, opt.X, opt.U, PARAMS)
    rs = recovery_resim.resimulate(opt, x0, gain, 1e3, gain=tracker)
    assert rs.outcome == "converged" and rs.t_end == pytest.approx(20.0)
    assert max(abs(v) for v in rs.final) < 1e-6
    # an independent integration of the same closed loop agrees
    final, peak = _closed_loop_independently(opt, tracker, gain, x0)
    assert np.max(np.abs(final)) < 1e-6
    assert peak < FALL_THRESHOLD
    assert np.allclose(final, rs.final, atol=1e-6)


def test_the_tracker_gain_at_the_horizon_is_the_lqr_gain(problem):
    x0 = (0.0, 0.0, 0.2, 0.0)
    opt = recovery_opt.solve(problem, x0, 0.8, recovery_opt.default_guess(problem, x0))
    tr = recovery_track.design_tracker(opt.t, opt.X, opt.U, PARAMS)
    K, P = recovery_track.lqr_origin(PARAMS)
    # python-control's lqr on (2.5) with the same weights: an independent solver
    import control

    A, B = model.linearize(PARAMS)
    st = recovery_track.TrackerSettings()
    Kc, _, _ = control.lqr(np.array(A), np.array(B).reshape(4, 1), np.diag(st.q_weights),
                           st.r_weight)
    assert np.allclose(K, np.ravel(Kc), rtol=1e-8)
    # the state at the horizon is ~0: the gain there is that of the origin
    assert np.allclose(tr(opt.t[-1]), K, rtol=1e-3)
    assert np.all(np.diff(tr.time) > 0)


# ------------------------------------------------------------ the barrier


def _mirror_z(x0):
    _, pb, a, pa = x0
    if a < 0:
        pb, a, pa = -pb, -a, -pa
    return a, PARAMS.p * pa - PARAMS.c * PARAMS.v * math.cos(a) * pb


def _falls_under_constant_curvature(x0, s, stop=5.0):
    """Jump psi_beta to s (an impulse of u), hold it: whether |alpha| reaches the fall."""
    k = PARAMS.c * PARAMS.v / PARAMS.p
    beta, pb, a, pa = x0
    z0 = [beta, s, a, pa + k * math.cos(a) * (s - pb)]

    def fell(t, z):
        return FALL_THRESHOLD - abs(z[2])

    fell.terminal = True
    sol = solve_ivp(lambda t, z: model.reduced_dynamics(t, z, 0.0, PARAMS), (0.0, stop), z0,
                    rtol=1e-10, atol=1e-12, events=fell)
    return bool(sol.t_events[0].size)


def test_the_barrier_rules_out_a_point_the_roll_energy_bound_cannot():
    x0 = recovery.study_points(300, 7, "none")[24]
    assert recovery.roll_energy_bound(x0, 1e3, PARAMS) == ""
    why = recovery.ruled_out(x0, 1e3, PARAMS)
    assert why.startswith("barrier:")
    a, z = _mirror_z(x0)
    curve = recovery_conditions.barrier_curve(a, z - recovery_conditions.Z_MARGIN, 1e3, PARAMS)
    assert curve.ok
    # the wall and the fall line are the curve's ends
    assert curve.z[0] == pytest.approx(PARAMS.c * PARAMS.v * 1e3 * math.cos(curve.alpha[0]),
                                       rel=1e-6)
    assert curve.alpha[-1] == pytest.approx(FALL_THRESHOLD, abs=1e-9)
    # brute force: on the curve, no curvature |s| <= B points below it (slopes by
    # finite differences of the traced points, s on a grid of 40001 values)
    slope = np.gradient(curve.z, curve.alpha)
    s = np.linspace(-1e3, 1e3, 40001)
    for i in range(5, len(curve.alpha) - 5, 7):
        da, dz = recovery_conditions.plane_rates(curve.alpha[i], curve.z[i], s, PARAMS)
        cross = dz - slope[i] * da
        scale = np.max(np.abs(dz)) + abs(slope[i]) * np.max(np.abs(da))
        assert np.min(cross) >= -1e-3 * scale, (i, curve.alpha[i])
    # simulations: every constant curvature tried lets it fall, and so do the controllers
    for sv in np.concatenate([np.linspace(-40, 40, 33), [-200.0, 200.0]]):
        assert _falls_under_constant_curvature(x0, sv)


def test_proved_points_are_not_ruled_out(problem, gain):
    pts = recovery.study_points(300, 7, "none")
    for i in (80, 83, 227, 232):  # recoverable (the tracker proves them)
        assert recovery.ruled_out(pts[i], 1e3, PARAMS) == ""
    # an easy point of the 45 deg limit: proved, and not ruled out
    B = recovery_limits.psi_beta_max("45")
    x0 = (0.0, 0.3, 0.6, 1.0)
    res = recovery_point.recover_point(problem, x0, B, gain)
    assert res["optimizer"] == "recovered" and res["tracker"] == "tv-lqr"
    assert recovery.ruled_out(x0, B, PARAMS) == ""


def test_slope_bounds_against_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(40):
        a = rng.uniform(0.05, 1.5)
        z = rng.uniform(-5, 20)
        B = rng.choice([0.48, 1.44, 1e3])
        lo, hi, s_lo = recovery_conditions.slope_bounds(a, z, B, PARAMS)
        s = np.linspace(-B, B, 200001)
        da, dz = recovery_conditions.plane_rates(a, z, s, PARAMS)
        neg, pos = da < 0, da > 0
        want_lo = np.max(dz[neg] / da[neg]) if neg.any() else -math.inf
        want_hi = np.min(dz[pos] / da[pos]) if pos.any() else math.inf
        if lo <= hi and math.isfinite(lo) and math.isfinite(want_lo):
            # the sup: never beaten on the grid, nor near its curvature; attained there
            assert want_lo <= lo + 1e-9 * abs(lo)
            assert lo - want_lo <= 1e-3 * max(1.0, abs(lo))
            fine = np.clip(s_lo + np.linspace(-1e-3, 1e-3, 2001) * max(1.0, B / 100), -B, B)
            dai, dzi = recovery_conditions.plane_rates(a, z, fine, PARAMS)
            ok = dai < 0
            assert np.max(dzi[ok] / dai[ok]) <= lo + 1e-9 * abs(lo)
            da0, dz0 = recovery_conditions.plane_rates(a, z, s_lo, PARAMS)
            assert dz0 / da0 == pytest.approx(lo, rel=1e-12)
        if lo <= hi and math.isfinite(hi) and math.isfinite(want_hi):
            assert want_hi >= hi - 1e-9 * abs(hi)
            assert want_hi - hi <= 1e-3 * max(1.0, abs(hi))


# ------------------------------------------------------------ the study on Dask


def _rows(folder):
    with open(folder / "points.csv") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:  # the times differ from run to run
        for k in [k for k in r if "wall" in k]:
            del r[k]
    return rows


def test_a_dask_run_equals_the_serial_one(tmp_path):
    kw = dict(n=2, seed=7, stop=20.0, progress=False, limits="45", include_none=False,
              controllers=("recovery", "forwarding"))
    serial = recovery.run_study(out=tmp_path / "s", serial=True, **kw)
    dask = recovery.run_study(out=tmp_path / "d", workers=2, **kw)
    assert _rows(tmp_path / "s") == _rows(tmp_path / "d")
    assert dask["run"]["executor"] == "dask LocalCluster" and dask["run"]["workers"] == 2
    assert serial["run"]["executor"] == "serial"
    case = json.loads((tmp_path / "d" / "summary.json").read_text())["limits"]["45"]
    assert set(case) >= {"points", "seed", "box", "optimizer_recovered_fraction",
                         "ruled_out_fraction", "open_fraction", "controllers"}
    assert set(case["controllers"]) == {"recovery", "forwarding"}
    assert (case["optimizer_recovered_fraction"] + case["ruled_out_fraction"]
            + case["open_fraction"]) == pytest.approx(1.0)
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == [
        "SECTION.md", "limit-45.png", "points.csv", "summary.json"]


# ------------------------------------------------------------ the neighbour pass


def test_nearest_proved_orders_by_the_mirrored_plane_distance():
    # (alpha, z) = (0.5, 1.0) for the first; the others written out by hand
    p, c, v = PARAMS.p, PARAMS.c, PARAMS.v
    x0 = (0.0, 0.0, 0.5, 1.0 / p)

    def state(a, z, pb=0.3):  # psi_alpha from z = p psi_alpha - c v cos(a) psi_beta
        return (1.0, pb, a, (z + c * v * math.cos(a) * pb) / p)

    proved = [(1, state(0.9, 1.0), "decay-1.5s"),     # 4.0 (alpha) + 0
              (2, state(-0.52, -1.5), "forwarding"),  # mirrored (0.52, 1.5): 0.2 + 0.5
              (3, state(0.5, 3.5), "hinf"),           # 0 + 2.5
              (4, state(0.45, 0.8), "recovery")]      # 0.5 + 0.2
    a, z = recovery_point.plane_coordinates(proved[1][1], PARAMS)
    assert a == pytest.approx(0.52, abs=1e-12) and z == pytest.approx(1.5, abs=1e-12)
    near = recovery_point.nearest_proved(x0, proved, PARAMS, k=3)
    assert [j for j, _, _ in near] == [4, 2, 3]


def test_the_neighbour_pass_proves_point_93_of_the_no_limit_set(problem, gain):
    """Point 93 was open: the decay guesses fail; point 191's proved path warm-starts it."""
    from moto_cosim.studies.recovery import tasks as recovery_tasks

    pts = recovery.study_points(300, 7, "none")
    x0, x191 = pts[93], pts[191]
    first = recovery_point.recover_point(problem, x0, 1e3, gain)
    assert first["optimizer"] == "not-found" and first["attempts"] == 2
    config = recovery_tasks.make_config(
        ["none"], {"none": 1e3}, {"none": [x0]}, 20.0, 1e-2, 0.01, ("forwarding",),
        recovery_opt.Settings(), recovery_track.TrackerSettings(), PARAMS)
    row = {"point": 93, "limit": "none", "beta0 [rad]": x0[0], "psi_beta0 [1/m]": x0[1],
           "alpha0 [rad]": x0[2], "psi_alpha0 [rad/s]": x0[3], "optimizer": "not-found",
           "attempts": 2, "opt_iterations": 400, "opt_wall [s]": 1.0, "wall [s]": 2.0}
    far = (0.0, 0.0, -0.05, 0.0)  # upright-ish, proved by anything: not among the nearest
    near = recovery_point.nearest_proved(x0, [(0, far, "decay-1.5s"),
                                              (191, tuple(x191), "decay-1.5s")], PARAMS, k=1)
    assert [j for j, _, _ in near] == [191]
    out = recovery_point.run_neighbour_task(config, ("none", 93, row, near))
    assert out["optimizer"] == "recovered" and out["warm_start"] == "neighbour-191"
    assert out["neighbour_pass"] is True and out["attempts"] == 3
    assert out["resim_outcome"] == "converged" and out["resim_final_max_abs_x"] < 1e-2
    assert out["resim_max_abs_alpha [rad]"] < FALL_THRESHOLD
    # the same proof by hand: 191's path, the solve from x0, an independent integration
    sol191 = recovery_opt.solve(problem, x191, 1e3, recovery_opt.default_guess(problem, x191, 1.5))
    assert sol191.success
    sign = 1.0 if (x0[2] >= 0) == (x191[2] >= 0) else -1.0
    opt = recovery_opt.solve(problem, x0, 1e3, (sign * sol191.X, sign * sol191.U))
    assert opt.success
    tracker = recovery_track.design_tracker(opt.t, opt.X, opt.U, PARAMS)
    final, peak = _closed_loop_independently(opt, tracker, gain, x0)
    assert np.max(np.abs(final)) < 1e-2 and peak < FALL_THRESHOLD
    assert np.max(np.abs(final)) == pytest.approx(out["resim_final_max_abs_x"], abs=1e-6)


def test_the_neighbour_tasks_are_the_open_points_with_first_pass_neighbours():
    pts = recovery.study_points(6, 7, "45")
    B = recovery_limits.psi_beta_max("45")
    rows = {("45", i): {"optimizer": "recovered", "warm_start": "forwarding"} for i in range(6)}
    rows[("45", 2)] = {"optimizer": "not-found", "warm_start": ""}
    rows[("45", 4)] = {"optimizer": "not-found", "warm_start": "", "neighbour_pass": True}
    rows[("45", 5)] = {"optimizer": "recovered", "warm_start": "neighbour-0",
                       "neighbour_pass": True}
    assert not any(recovery.ruled_out(pts[i], B, PARAMS) for i in range(6))
    tasks = recovery._neighbour_tasks(rows, ("45",), {"45": pts}, {"45": B}, PARAMS)
    # 2 only: 4 had its neighbour pass (an interrupted run), the others are proved
    assert [t[1] for t in tasks] == [2]
    assert tasks[0][2] is rows[("45", 2)]
    for lb, i, row, near in tasks:
        # the neighbours: the points the first pass proved (not 2, 4 nor 5), nearest first
        assert sorted(j for j, _, _ in near) == [0, 1, 3]
        assert near == recovery_point.nearest_proved(
            pts[i], [(j, tuple(pts[j]), "forwarding") for j in (0, 1, 3)], PARAMS)


def test_the_finer_grid_proves_point_54_of_the_no_limit_set(problem, gain):
    """Point 54 was open: the decay guesses fail on the study's grid, not on the finer one."""
    from moto_cosim.studies.recovery import tasks as recovery_tasks

    x0 = recovery.study_points(300, 7, "none")[54]
    first = recovery_point.recover_point(problem, x0, 1e3, gain)
    assert first["optimizer"] == "not-found" and first["attempts"] == 2
    config = recovery_tasks.make_config(
        ["none"], {"none": 1e3}, {"none": [x0]}, 20.0, 1e-2, 0.01, ("forwarding",),
        recovery_opt.Settings(), recovery_track.TrackerSettings(), PARAMS)
    assert config["fine_grid"] == {"fine_step": 0.005, "fine_until": 1.0}
    row = {"point": 54, "limit": "none", "beta0 [rad]": x0[0], "psi_beta0 [1/m]": x0[1],
           "alpha0 [rad]": x0[2], "psi_alpha0 [rad/s]": x0[3], "optimizer": "not-found",
           "attempts": 2, "opt_iterations": 400, "opt_wall [s]": 1.0, "wall [s]": 2.0}
    out = recovery_point.run_neighbour_task(config, ("none", 54, row, []))
    assert out["optimizer"] == "recovered" and out["warm_start"] == "fine-decay-1.5s"
    assert out["attempts"] == 3 and out["resim_outcome"] == "converged"
    assert out["resim_final_max_abs_x"] < 1e-2
    # the solve on the finer grid by hand: 200 knots of 0.005 s, then 90 of 0.1 s
    fine = recovery_tasks.problem(config, fine=True)
    assert fine.n == 290 and fine.t[200] == pytest.approx(1.0, abs=1e-15)
    opt = recovery_opt.solve(fine, x0, 1e3, recovery_opt.default_guess(fine, x0, 1.5))
    assert opt.success
    tracker = recovery_track.design_tracker(opt.t, opt.X, opt.U, PARAMS)
    final, peak = _closed_loop_independently(opt, tracker, gain, x0)
    assert np.max(np.abs(final)) < 1e-2 and peak < FALL_THRESHOLD
    assert np.max(np.abs(final)) == pytest.approx(out["resim_final_max_abs_x"], abs=1e-6)
