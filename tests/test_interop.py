"""The FMUs in FMI importers this project did not write.

* libcosim (DNV's Open Simulation Platform engine, ``libcosimpy``) loads the
  ``.ssd`` that ``moto_cosim.ssp.write_system`` writes for a scenario and
  simulates it: it gives our master's ``jacobi`` trajectories to round-off,
  and converges to the continuous reference at first order in h;
* an FMU container built by ``fmucontainer`` (fmu-manipulation-toolbox) from
  plant, forwarding controller and disturbance, simulated by
  ``fmpy.simulate_fmu``, gives our master's ``jacobi`` trajectories;
* a C program (``tests/c_host/fmu_driver.c``, compiled here with the system C
  compiler) dlopens an FMU binary and steps it: it gives what fmpy gives.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np
import pytest

from moto_cosim import container, libcosim, master, model, reference, scenarios, ssp

STATES = model.STATE_NAMES
PLANT_STATES = ["plant." + s for s in STATES]
OUTPUTS = PLANT_STATES + ["controller.u"]

#: (scenario, macro step h in s, stop time in s): the three loops of the issue.
#: The forwarding case starts far from upright (x0 = (1, 5, 1, 5)): with the
#: one-step delay of the Jacobi exchange it needs a short step.
LOOPS = [
    pytest.param("ch3-state-feedback-set2-nonlinear", 0.01, 2.0, id="plant+state-feedback"),
    pytest.param("ch3-observer-set2-nonlinear", 0.01, 2.0, id="plant+observer+state-feedback"),
    pytest.param("ch5-case3-forwarding", 0.001, 0.5, id="plant+forwarding+disturbance"),
]

#: Largest |libcosim - master jacobi| and |container - master jacobi| (issue 6).
SAME = 1e-9


def _system(fmus, name, h, stop):
    files = {comp: fmus[cls] for comp, cls in scenarios.fmu_names(name).items()}
    return scenarios.to_system(name, files=files, stop=stop, step=h, algorithm="jacobi")


def _outputs(name):
    out = list(OUTPUTS)
    if scenarios.get_scenario(name).observer is not None:
        out += ["observer.%s_hat" % s for s in STATES]
    return out


def _max_diff(a, b, columns):
    return {c: float(np.max(np.abs(a[c] - b[c]))) for c in columns}


# ------------------------------------------------------------------ libcosim
@pytest.fixture(scope="module")
def ssd_files(fmus, tmp_path_factory):
    """Scenario name -> (System, the .ssd written by ssp.write_system) per (h, stop)."""
    root = tmp_path_factory.mktemp("ssd")
    cache = {}

    def get(name, h, stop):
        key = (name, h, stop)
        if key not in cache:
            system = _system(fmus, name, h, stop)
            path = ssp.write_system(system, root / ("%s_%g" % (name, h)) / "SystemStructure.ssd")
            cache[key] = (system, path)
        return cache[key]

    return get


@pytest.mark.parametrize("name, h, stop", LOOPS)
def test_libcosim_gives_the_master_jacobi_trajectories(ssd_files, name, h, stop):
    system, path = ssd_files(name, h, stop)
    outputs = _outputs(name)
    lc = libcosim.simulate(path, stop, h, outputs=outputs)
    ours = master.simulate(system, stop_time=stop, step=h, algorithm="jacobi", outputs=outputs)
    assert lc.status == "completed", lc.message
    assert ours.status == "completed", ours.message
    n = int(round(stop / h))
    assert len(lc.data) == len(ours.data) == n + 1
    np.testing.assert_array_equal(lc.data["time"], ours.data["time"])
    diff = _max_diff(lc.data, ours.data, outputs)
    assert max(diff.values()) <= SAME, diff
    # the loop really moved: the roll angle changes by more than 10 % of its start
    alpha = lc.data["plant.alpha"]
    assert np.ptp(alpha) > 0.1 * abs(alpha[0]) > 0


def _distance_to_continuous(ssd_files, name, h, stop):
    """max_k |x(t_k) - x_cont(t_k)| per state, libcosim at step h."""
    _, path = ssd_files(name, h, stop)
    lc = libcosim.simulate(path, stop, h, outputs=PLANT_STATES)
    assert lc.status == "completed", lc.message
    setup = scenarios.reference_setup(name)
    assert setup.loop is not None, setup.note
    cont = reference.simulate_continuous(setup.loop, setup.x0, stop, t_eval=lc.data["time"])
    assert cont.status == "completed"
    return np.array([np.max(np.abs(lc.data["plant." + s] - cont.data[s])) for s in STATES])


@pytest.mark.parametrize("name, h, stop", LOOPS)
def test_libcosim_converges_at_first_order_to_the_continuous_reference(ssd_files, name, h, stop):
    # O(h): halving the step halves the distance to the continuous loop
    # (solve_ivp, rtol 1e-10), state by state.
    e_h = _distance_to_continuous(ssd_files, name, h, stop)
    e_h2 = _distance_to_continuous(ssd_files, name, h / 2, stop)
    ratio = e_h2 / e_h
    assert np.all((ratio > 0.3) & (ratio < 0.7)), dict(zip(STATES, ratio))


REPO = Path(__file__).resolve().parent.parent


def test_libcosim_runs_a_committed_scenario_file(fmus):
    # results/<scenario>/system.ssd as `moto-cosim run` wrote it (FMUs in
    # build/fmu), with the step of its experiment (1 ms)
    path = REPO / "results" / "ch3-state-feedback-set2-nonlinear" / "system.ssd"
    system = ssp.read_system(path)
    assert system.experiment.step == 0.001
    lc = libcosim.simulate(path, stop_time=1.0, outputs=OUTPUTS)
    ours = master.simulate(system, stop_time=1.0, algorithm="jacobi", outputs=OUTPUTS)
    assert lc.status == ours.status == "completed"
    assert len(lc.data) == 1001
    assert max(_max_diff(lc.data, ours.data, OUTPUTS).values()) <= SAME


def test_libcosim_starts_at_the_experiment_start_time(fmus, tmp_path):
    # the disturbance depends on t: both engines must see t_k = t0 + k h
    name, h, t0, stop = "ch5-case3-forwarding", 0.001, 0.25, 0.35
    system = _system(fmus, name, h, stop)
    system.experiment = ssp.Experiment(start_time=t0, stop_time=stop, step=h)
    path = ssp.write_system(system, tmp_path / "SystemStructure.ssd")
    outputs = OUTPUTS + ["disturbance.dv"]
    lc = libcosim.simulate(path, stop, h, outputs=outputs)
    ours = master.simulate(system, stop_time=stop, step=h, algorithm="jacobi", outputs=outputs)
    assert lc.status == ours.status == "completed"
    np.testing.assert_allclose(lc.data["time"], t0 + np.arange(101) * h, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(lc.data["time"], ours.data["time"])
    assert max(_max_diff(lc.data, ours.data, outputs).values()) <= SAME
    with pytest.raises(libcosim.LibcosimError, match="after the start time 0.25"):
        libcosim.simulate(path, 0.3405, h)


def test_libcosim_keeps_the_rows_up_to_a_fall(ssd_files):
    # at h = 10 ms the one-step delay of the Jacobi exchange makes the
    # forwarding case fall at once (it completes at 5 ms): both engines stop
    # after the same communication point with the same samples
    name, h, stop = "ch5-case3-forwarding", 0.01, 0.5
    system, path = ssd_files(name, h, stop)
    lc = libcosim.simulate(path, stop, h, outputs=OUTPUTS)
    ours = master.simulate(system, stop_time=stop, step=h, algorithm="jacobi", outputs=OUTPUTS)
    assert ours.status == "fell"
    assert lc.status == "error" and "plant" in lc.message
    assert lc.steps == len(ours.data) - 1 < stop / h
    np.testing.assert_array_equal(lc.data["time"], ours.data["time"])
    assert max(_max_diff(lc.data, ours.data, OUTPUTS).values()) <= SAME


def test_libcosim_refuses_a_step_it_cannot_represent(ssd_files):
    _, path = ssd_files("ch3-state-feedback-set2-nonlinear", 0.01, 2.0)
    with pytest.raises(libcosim.LibcosimError, match="nanoseconds"):
        libcosim.simulate(path, 1.0, 0.25e-9)
    with pytest.raises(libcosim.LibcosimError, match="whole number of steps"):
        libcosim.simulate(path, 1.0, 0.3)
    with pytest.raises(libcosim.LibcosimError, match="no variable 'plant.gamma'"):
        libcosim.simulate(path, 1.0, 0.01, outputs=["plant.gamma"])
    with pytest.raises(libcosim.LibcosimError, match="does not exist"):
        libcosim.simulate(path.parent / "missing.ssd", 1.0, 0.01)


# ---------------------------------------------------------------- container
def test_fmu_container_gives_the_master_jacobi_trajectories(fmus, tmp_path):
    import fmpy

    name, h, stop = "ch5-case3-forwarding", 0.001, 0.5  # plant + forwarding + disturbance
    system = _system(fmus, name, h, stop)
    assert set(system.components) == {"plant", "controller", "disturbance"}
    outputs = OUTPUTS + ["disturbance.dv", "disturbance.n1"]
    fmu = container.build_container(system, h, tmp_path / "motorcycle_loop.fmu", outputs)
    exposed = [container.output_name(key) for key in outputs]
    res = fmpy.simulate_fmu(str(fmu), stop_time=stop, step_size=h, output_interval=h,
                            output=exposed)
    ours = master.simulate(system, stop_time=stop, step=h, algorithm="jacobi", outputs=outputs)
    assert ours.status == "completed", ours.message
    assert len(res) == len(ours.data) == int(round(stop / h)) + 1
    np.testing.assert_allclose(res["time"], ours.data["time"], rtol=0, atol=1e-12)
    diff = {key: float(np.max(np.abs(res[e] - ours.data[key]))) for key, e in zip(outputs, exposed)}
    assert max(diff.values()) <= SAME, diff
    assert np.ptp(res["disturbance_dv"]) > 0.01  # the disturbance is in the loop


def test_fmu_container_refuses_a_bad_name(fmus, tmp_path):
    system = _system(fmus, "ch3-state-feedback-set2-nonlinear", 0.01, 1.0)
    with pytest.raises(container.ContainerError, match="C identifier"):
        container.build_container(system, 0.01, tmp_path / "my-loop.fmu", OUTPUTS)
    with pytest.raises(container.ContainerError, match="component 'plant'"):
        container.build_container(system, 0.01, tmp_path / "plant.fmu", OUTPUTS)
    with pytest.raises(container.ContainerError, match="component.variable"):
        container.build_container(system, 0.01, tmp_path / "loop.fmu", ["beta"])
    with pytest.raises(container.ContainerError, match="step"):
        container.build_container(system, 0.0, tmp_path / "loop.fmu", OUTPUTS)


# ------------------------------------------------------------------- C host
DRIVER_SOURCE = Path(__file__).parent / "c_host" / "fmu_driver.c"


def _libpython():
    """The shared libpython of this interpreter (sysconfig LIBDIR/LDLIBRARY), or None."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    multiarch = sysconfig.get_config_var("MULTIARCH") or ""
    for name in (sysconfig.get_config_var("LDLIBRARY"), sysconfig.get_config_var("INSTSONAME")):
        for folder in (libdir, os.path.join(libdir, multiarch)):
            path = Path(folder, name or "")
            if name and ".so" in path.name and path.is_file():
                return path
    return None


@pytest.fixture(scope="module")
def c_driver(tmp_path_factory):
    """The compiled C driver, or a skip naming what is missing."""
    import fmpy

    if not sys.platform.startswith("linux"):
        pytest.skip("the C driver uses dlopen and LD_PRELOAD as on Linux")
    cc = next((shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
    if cc is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH to build tests/c_host/fmu_driver.c")
    headers = Path(fmpy.__file__).parent / "c-code"
    if not (headers / "fmi2FunctionTypes.h").is_file():
        pytest.skip("fmpy does not ship the FMI 2.0 headers (fmpy/c-code)")
    libpython = _libpython()
    if libpython is None:
        pytest.skip("this Python has no shared libpython (built without --enable-shared): "
                    "a C host cannot load pythonfmu FMUs with it")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_driver"
    proc = subprocess.run(
        [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-I", str(headers),
         str(DRIVER_SOURCE), "-o", str(exe), "-ldl"],
        capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe, libpython


def _host_env(libpython, how):
    """Environment of a C host: libpython preloaded, and the interpreter found."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "LD_PRELOAD")}
    if libpython is not None:
        env["LD_PRELOAD"] = str(libpython)
    if how == "path":  # this environment's python3 first on PATH
        env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    elif how == "pythonhome":
        env["PYTHONHOME"] = sys.base_prefix
    return env


def _run_driver(c_driver, fmu, tmp_path, h, n, parameters, inputs, outputs, how="path",
                preload=True):
    """Run one FMU through the C driver; returns (CompletedProcess, {name: array})."""
    import fmpy

    exe, libpython = c_driver
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(fmu), unzipdir=tempfile.mkdtemp(dir=tmp_path))
    binary = Path(unzipped, "binaries", fmpy.platform, md.coSimulation.modelIdentifier + ".so")
    args = [str(exe), "--binary", str(binary), "--resources", Path(unzipped, "resources").as_uri(),
            "--guid", md.guid, "--name", md.modelName.lower(), "--step", repr(h),
            "--steps", str(n), "--outputs", ",".join(str(vr[o]) for o in outputs)]
    for key, value in parameters.items():
        args += ["--real", "%d=%r" % (vr[key], float(value))]
    if inputs is not None:
        names = [k for k in inputs.dtype.names if k != "time"]
        path = tmp_path / (md.modelName + "_inputs.csv")
        rows = ["time," + ",".join(names)]
        rows += [",".join(repr(float(x)) for x in row) for row in inputs[["time"] + names]]
        path.write_text("\n".join(rows) + "\n")
        args += ["--inputs", str(path), ",".join(str(vr[k]) for k in names)]
    env = _host_env(libpython if preload else None, how)
    proc = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    if proc.returncode != 0:
        return proc, None
    table = np.loadtxt(proc.stdout.splitlines(), delimiter=",", skiprows=1, ndmin=2)
    data = {"time": table[:, 0]}
    data.update({o: table[:, i + 1] for i, o in enumerate(outputs)})
    return proc, data


def _signals(n, h, **funcs):
    time = np.arange(n + 1) * h
    out = np.zeros(n + 1, dtype=[("time", "f8")] + [(k, "f8") for k in funcs])
    out["time"] = time
    for key, f in funcs.items():
        out[key] = f(time)
    return out


#: (FMU, parameters, input signals (functions of t), outputs compared)
C_HOST_CASES = [
    pytest.param(
        "MotorcyclePlant", {"alpha0": 0.02, "psi_alpha0": -0.05},
        {"u": lambda t: 0.3 * np.sin(3.0 * t), "w4": lambda t: 0.1 * np.cos(2.0 * t)},
        list(STATES) + ["phi", "x"], id="plant"),
    pytest.param(
        "StateFeedbackController", {"K3": 60.0},
        {"beta": lambda t: 0.1 * np.cos(t), "psi_beta": lambda t: 0.05 * np.sin(2 * t),
         "alpha": lambda t: 0.2 * np.sin(3 * t), "psi_alpha": lambda t: 0.6 * np.cos(3 * t)},
        ["u"], id="state-feedback"),
]


@pytest.mark.parametrize("name, parameters, funcs, outputs", C_HOST_CASES)
def test_c_host_gives_what_fmpy_gives(c_driver, fmus, tmp_path, name, parameters, funcs,
                                      outputs):
    import fmpy

    h, n = 0.01, 50
    inputs = _signals(n, h, **funcs)
    proc, ours = _run_driver(c_driver, fmus[name], tmp_path, h, n, parameters, inputs, outputs)
    assert proc.returncode == 0, proc.stderr
    ref = fmpy.simulate_fmu(str(fmus[name]), stop_time=n * h, step_size=h, output_interval=h,
                            start_values=parameters, input=inputs, output=outputs)
    assert len(ref) == len(ours["time"]) == n + 1
    np.testing.assert_allclose(ours["time"], ref["time"], rtol=0, atol=1e-12)
    for key in outputs:
        np.testing.assert_allclose(ours[key], ref[key], rtol=1e-12, atol=1e-15, err_msg=key)
    assert all(np.ptp(ours[key]) > 0 for key in outputs)  # the signals moved


def test_c_host_with_pythonhome_instead_of_path(c_driver, fmus, tmp_path):
    # PYTHONHOME = the base installation also gives the embedded interpreter
    # its standard library; the FMU needs nothing else.
    h, n = 0.01, 20
    params = {"alpha0": 0.05}
    _, by_path = _run_driver(c_driver, fmus["MotorcyclePlant"], tmp_path, h, n, params, None,
                             ["alpha"], how="path")
    proc, by_home = _run_driver(c_driver, fmus["MotorcyclePlant"], tmp_path, h, n, params, None,
                                ["alpha"], how="pythonhome")
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(by_home["alpha"], by_path["alpha"])
    assert by_home["alpha"][-1] > 0.05  # the upright position is unstable


def test_c_host_needs_no_preload(c_driver, fmus, tmp_path):
    # the native runtime loads the recorded libpython itself
    h, n = 0.01, 20
    params = {"alpha0": 0.05}
    _, preloaded = _run_driver(c_driver, fmus["MotorcyclePlant"], tmp_path, h, n, params, None,
                               ["alpha"])
    proc, plain = _run_driver(c_driver, fmus["MotorcyclePlant"], tmp_path, h, n, params, None,
                              ["alpha"], how="none", preload=False)
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(plain["alpha"], preloaded["alpha"])
    assert plain["alpha"][-1] > 0.05
