"""A PD position law on the reference one step ahead: a law with a preview.

    V = clamp(k_p (y_d(t + T) - y) + k_d (dy_d(t + T) - dy), u_clamp_min, u_clamp_max)

with T = ``preview_spacing`` s: ``PREVIEW = (2, T)``, so the node passes the reference at
the sample's stamp and at stamp + T (``preview[1]``). Parameters (section
``pd_preview_node``): ``k_p`` V/m, ``k_d`` V s/m, ``preview_spacing`` s, ``u_clamp_min``
and ``u_clamp_max`` V. The example of docs/controllers.md, "Writing your own law".
"""
from pneumatic_common.params import ConfigError, require
from pneumatic_controllers.controller import Controller, clamp


class PdPreview(Controller):
    TERM_NAMES = ('error_ahead', 'p', 'd')

    def __init__(self, k_p, k_d, spacing, u_min, u_max):
        self.k_p, self.k_d, self.u_min, self.u_max = k_p, k_d, u_min, u_max
        self.PREVIEW = (2, spacing)          # the reference at t and t + spacing
        super().__init__()

    def _update(self, sample, reference, dt, preview):
        y, dy = sample[0], sample[1]
        y_ahead, dy_ahead = preview[1][0], preview[1][1]
        p, d = self.k_p * (y_ahead - y), self.k_d * (dy_ahead - dy)
        voltage = clamp(p + d, self.u_min, self.u_max)
        return voltage, {'error_ahead': y_ahead - y, 'p': p, 'd': d,
                         'saturated': float(voltage != p + d)}


def from_parameters(values):          # the factory: the node's flat parameter values
    law = PdPreview(require(values, 'k_p'), require(values, 'k_d'),
                    require(values, 'preview_spacing'), require(values, 'u_clamp_min'),
                    require(values, 'u_clamp_max'))
    if not law.u_min < law.u_max:
        raise ConfigError('parameter "u_clamp_min" must be below u_clamp_max')
    return law
