"""FMU ``StateFeedbackController``: u = -K x, a thin adapter over moto_cosim.model.

Standard library, pythonfmu and the embedded ``moto_cosim`` package only.
"""

import moto_cosim_fmu as base


class StateFeedbackController(base.LinearFeedbackController):
    description = (
        "Linear state feedback u = -K x of Yuan (2007), chapter 3, (3.2), with "
        "the pole-placement gain K of pole set 2 (3.5), s = -20 +- 4j, -4, -1 "
        "(gain (3.7)), computed at build time by moto_cosim.design."
        "place_state_feedback on the linearization (2.5); K1..K4 are tunable. "
        "Optional saturation: u is clipped to [-u_max, u_max] (u_max = 0: none). "
        "u is computed from the current inputs when it is read (direct "
        "feedthrough, no delay). Fed with the estimates of LuenbergerObserver it "
        "is the output-feedback controller (3.15)-(3.16)."
    )
    SIGN = -1.0
