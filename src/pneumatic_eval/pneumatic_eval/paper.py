"""What Weist & Arteaga report (section III and the conclusions), for comparison tables.

These are the paper's published figures, not ours: every figure of ours is computed from a
run. The paper states one "error" per controller; it reads as the largest tracking error
once the response has settled (PID: 5 mm in III.A, 5.7 mm in the conclusions).
"""

PAPER = 'J. Weist, M. A. Arteaga, Comparison of different control algorithms for pneumatic actuators'

#: controller -> reported figures
REPORTED = {
    'pid': {'I_eu': 5.0308e-3, 'max_error_m': 5.0e-3, 'max_error_conclusions_m': 5.7e-3,
            'gains': 'Kp 2.5e-6, Ki 1.8e-7, Kd 2.5e-7'},
    'fl': {'I_eu': 2.5363e-3, 'max_error_m': 1.5e-3,
           'gains': 'poles -6, -100, -100: ka 206, kv 11200, ky 60000'},
    'smc': {'I_eu': 1.8213e-3, 'max_error_m': 4.0e-4,
            'gains': 'lambda 150, ks 25, phi 4; n0 926.8, d1 405.8, d2 17.27'},
}

TRIAL = 'sine 1 Hz, amplitude 0.15 m, bias 0.25 m; piston at rest at 0.25 m'

#: The figures of :data:`REPORTED` every comparison table shows.
FIGURES = ('I_eu', 'max_error_m')


def reported(law: str) -> dict:
    """The paper's figures for ``law`` (:data:`REPORTED`); for a law the paper does not
    treat, each of :data:`FIGURES` None with its reason under ``unavailable``."""
    if law in REPORTED:
        return REPORTED[law]
    reason = f'the paper reports no figure for the law "{law}" (only {", ".join(REPORTED)})'
    return {**{key: None for key in FIGURES}, 'unavailable': {key: reason for key in FIGURES}}
