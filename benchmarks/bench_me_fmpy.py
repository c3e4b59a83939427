"""fmpy against the continuous reference: the plant's Model Exchange interface.

MotorcyclePlant alone (alpha0 = 0.01, no input: it falls), FMI 2.0 and 3.0,
with fmpy's CVode (relative_tolerance 1e-10) and Euler (h = 2 ms and 1 ms;
fmpy's Euler takes one step per output interval), against solve_ivp
(RK45, rtol 1e-12) on moto_cosim.model. Prints the fall
times and the largest |alpha| errors. About 10 s.

    python benchmarks/bench_me_fmpy.py
"""
import fmpy, numpy as np
from scipy.integrate import solve_ivp
from moto_cosim import model
p = model.Params()
def f(t, z): return model.reduced_dynamics(t, z[:4], 0.0, p) + list(model.position_rates(z[0], p.v))
def fall(t, z): return model.FALL_ANGLE - abs(z[2])
fall.terminal = True
ref = solve_ivp(f, (0, 3), [0,0,0.01,0,0,0], rtol=1e-12, atol=1e-14, events=fall, dense_output=True)
tf = ref.t_events[0][0]
print("reference fall time", repr(tf))
for v, d in (("2.0", "build/fmu"), ("3.0", "build/fmu3")):
    fmu = d + "/MotorcyclePlant.fmu"
    r = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", start_values={"alpha0": 0.01}, stop_time=3.0, output_interval=0.05, relative_tolerance=1e-10, output=["alpha", "psi_alpha"])
    ins = r["time"] < tf - 1e-9
    print("FMI", v, "CVode rtol 1e-10: fall at", repr(r["time"][-1]), "dt", r["time"][-1]-tf, "max|alpha err|", np.max(np.abs(r["alpha"][ins]-ref.sol(r["time"][ins])[2])))
    for h in (2e-3, 1e-3):
        r = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", solver="Euler", step_size=h, output_interval=h, start_values={"alpha0": 0.01}, stop_time=1.0, output=["alpha"])
        print("FMI", v, "Euler h", h, "max|alpha err| on [0,1]", np.max(np.abs(r["alpha"]-ref.sol(r["time"])[2])))
