"""Per-step cost of the co-simulation master (moto_cosim.master.simulate).

Runs the motorcycle plant with the state-feedback controller (u = -K x, the
plant's measured states fed back) for each coupling scheme and prints the wall
time per macro step, recording every output or only the four states. For
comparison it times the same FMI calls made by hand, once through fmpy's
FMU2Slave methods (getReal/setReal/doStep) and once through the raw ctypes
entry points: the latter is what the FMUs cost, the difference to the master
is the master's own overhead.

    PYTHONPATH=. python benchmarks/bench_master.py [--steps 2000] [--step 1e-3]
"""

import argparse
import ctypes
import shutil
import time

from moto_cosim import design, model
from moto_cosim.build import fmu_path
from moto_cosim.master import simulate
from moto_cosim.ssp import System

STATES = model.STATE_NAMES
X0 = {"beta0": 0.1, "psi_beta0": 0.1, "alpha0": 0.1, "psi_alpha0": 0.1}


def closed_loop():
    K = design.place_state_feedback()
    system = System("bench")
    system.add_component("plant", fmu_path("MotorcyclePlant"), X0)
    system.add_component("controller", fmu_path("StateFeedbackController"),
                         {"K%d" % (i + 1): float(K[i]) for i in range(4)})
    for n in STATES:
        system.connect("plant.%s_meas" % n, "controller." + n)
    system.connect("controller.u", "plant.u")
    return system


def per_step(fn, steps, repeat=3):
    """Best of ``repeat`` runs of ``fn`` (``steps`` steps each), microseconds per step."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best / steps * 1e6


def hand_loops(steps, h):
    """The master's per-step FMI calls of the sampled scheme (states recorded), by hand."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    K = design.place_state_feedback()
    out = {}
    slaves, folders = [], []
    try:
        vrs = {}
        for name, params in (("MotorcyclePlant", X0),
                             ("StateFeedbackController",
                              {"K%d" % (i + 1): float(K[i]) for i in range(4)})):
            path = str(fmu_path(name))
            md = read_model_description(path)
            folder = extract(path)
            folders.append(folder)
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            v = {x.name: x.valueReference for x in md.modelVariables}
            for k, value in params.items():
                fmu.setReal([v[k]], [value])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            slaves.append(fmu)
            vrs[name] = v
        plant, ctrl = slaves
        pv, cv = vrs["MotorcyclePlant"], vrs["StateFeedbackController"]
        meas = [pv[n + "_meas"] for n in STATES]
        states = [pv[n] for n in STATES]
        cin = [cv[n] for n in STATES]

        def fmpy_loop():
            for k in range(steps):
                t = k * h
                ctrl.setReal(cin, plant.getReal(meas))
                plant.setReal([pv["u"]], ctrl.getReal([cv["u"]]))
                plant.getReal(states)
                ctrl.getReal([cv["u"]])
                plant.doStep(t, h)
                ctrl.doStep(t, h)

        out["fmpy FMU2Slave methods, by hand"] = per_step(fmpy_loop, steps)

        u32 = ctypes.c_uint
        meas_a, cin_a = (u32 * 4)(*meas), (u32 * 4)(*cin)
        states_a, u_a, pu_a = (u32 * 4)(*states), (u32 * 1)(cv["u"]), (u32 * 1)(pv["u"])
        b4, b1, rec = (ctypes.c_double * 4)(), (ctypes.c_double * 1)(), (ctypes.c_double * 5)()
        pg, ps, pd = (plant._functions[f] for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
        cg, cs, cd = (ctrl._functions[f] for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
        pc, cc = plant.component, ctrl.component

        def raw_loop():
            for k in range(steps):
                t = k * h
                pg(pc, meas_a, 4, b4)
                cs(cc, cin_a, 4, b4)
                cg(cc, u_a, 1, b1)
                ps(pc, pu_a, 1, b1)
                pg(pc, states_a, 4, rec)
                cg(cc, u_a, 1, rec)
                pd(pc, t, h, 1)
                cd(cc, t, h, 1)

        out["raw ctypes FMI calls, by hand"] = per_step(raw_loop, steps)
    finally:
        for fmu in slaves:
            fmu.freeInstance()
        for folder in folders:
            shutil.rmtree(folder, ignore_errors=True)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="macro steps per run")
    parser.add_argument("--step", type=float, default=1e-3, help="macro step h, s")
    args = parser.parse_args(argv)
    steps, h = args.steps, args.step
    system = closed_loop()
    simulate(system, stop_time=10 * h, step=h)  # extract and load once
    states = ["plant." + n for n in STATES] + ["controller.u"]
    print("plant + state-feedback controller, %d steps of h = %g s" % (steps, h))
    print("%-44s %10s" % ("", "us/step"))
    for algorithm in ("sampled", "jacobi", "gauss-seidel"):
        for label, outputs in (("every output", None), ("states and u", states)):
            cost = per_step(lambda: simulate(system, stop_time=steps * h, step=h,
                                             algorithm=algorithm, outputs=outputs), steps)
            print("%-44s %10.1f" % ("master %s, %s" % (algorithm, label), cost))
    for label, cost in hand_loops(steps, h).items():
        print("%-44s %10.1f" % (label, cost))


if __name__ == "__main__":
    main()
