"""FMU ``HinfController``: u = +K x with the robust H-infinity gain.

A thin adapter over moto_cosim.model; standard library, pythonfmu and the
embedded ``moto_cosim`` package only.
"""

import moto_cosim_fmu as base


class HinfController(base.LinearFeedbackController):
    description = (
        "Robust H-infinity state feedback u = +K x of Yuan (2007), chapter 4 "
        "(sign convention of chapter 4), with the gain K = Q^-1 Y of the LMI "
        "(4.25) (rho = 0.4, the Appendix C value), computed at build time by "
        "moto_cosim.design.design_hinf; the thesis prints K = (189.1086, "
        "-228.9145, -220.8756, -55.8949) (4.27). K1..K4 are tunable. Optional "
        "saturation: u is clipped to [-u_max, u_max] (u_max = 0: none). u is "
        "computed from the current inputs when it is read (direct feedthrough)."
    )
    SIGN = 1.0
