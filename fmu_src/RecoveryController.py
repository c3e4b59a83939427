"""FMU ``RecoveryController``: the recovery law of issue 16 (moto_cosim.model.recovery_control).

A thin adapter over moto_cosim.model.recovery_control; standard library,
pythonfmu and the embedded ``moto_cosim`` package only.
"""

import moto_cosim_fmu as base
from moto_cosim import model

_GAINS = (
    ("k_psi", "1/s", "rate of the curvature loop near the origin (> 0)"),
    ("k_alpha", "1/s", "roll loop gain: roll-rate target per roll error (> 0)"),
    ("k_beta", "rad/rad", "lean reference per yaw angle"),
    ("k_psib", "m.rad", "lean reference per curvature"),
    ("alpha_max", "rad", "largest lean reference (> 0)"),
    ("omega_max", "rad/s", "largest roll rate asked for (> 0)"),
    ("k_fast", "1/s", "rate of the curvature loop far from the roll-rate target (> 0)"),
    ("omega_s", "rad/s", "roll-rate error at which the rate is half-way to k_fast (> 0)"),
    ("psi_beta_limit", "1/m", "steering limit respected, |psi_beta| <= it (> 0; 1e3: none)"),
    ("escape_margin", "1", "smallest 1 + p psi_beta_ref sin(alpha) allowed (< 1)"),
)
_POSITIVE = ("k_psi", "k_alpha", "alpha_max", "omega_max", "k_fast", "omega_s",
             "psi_beta_limit")


class RecoveryController(base.StaticController):
    description = (
        "Recovery controller of moto_cosim (issue 16, moto_cosim.model.recovery_control): "
        "a cascade yaw -> lean reference alpha_ref = alpha_max tanh((k_beta beta + k_psib "
        "psi_beta)/alpha_max) -> roll-rate target omega_d = -omega_max tanh(k_alpha (alpha "
        "- alpha_ref)/omega_max) -> curvature reference r = psi_beta + p (omega_d - "
        "psi_alpha)/(c v cos alpha), clipped to |r| <= psi_beta_limit and 1 + p r sin(alpha) "
        ">= escape_margin -> u = k (r - psi_beta), k from k_psi (near the target) to k_fast. "
        "Its linearization at the origin has the poles of moto_cosim.recovery_design "
        "(-20 +- 4j, -5, -1.2). Defined for every alpha (cos alpha >= 1e-3 in r), so a "
        "noisy alpha beyond pi/2 is no error. u is computed from the current "
        "inputs when it is read (direct feedthrough)."
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        f = self._defaults
        P = self._parameter
        self._constants("pcv")
        for name, unit, text in _GAINS:
            P(name, f[name], unit, text)
        self._controller_io(self._parameter_names)

    def _configure(self):
        v = self._values
        for name in _POSITIVE:
            if not v[name] > 0.0:
                raise self._parameter_error(
                    "parameter %r must be > 0, got %r" % (name, v[name]))
        if not v["escape_margin"] < 1.0:
            raise self._parameter_error(
                "parameter 'escape_margin' must be < 1, got %r" % (v["escape_margin"],))
        params = model.Params(p=v["p"], c=v["c"], v=v["v"])
        return params, tuple(v[k] for k in model.RECOVERY_GAINS)

    def _law(self, x, config):
        params, gains = config
        return model.recovery_control(x, params, *gains)
