"""THE table of the parameters ``identify`` can estimate: one row each.

A row names the parameter by its config/axis.yaml key, gives its symbol and unit, the stage
whose equation fits it first (``motion``: eq. (3), ``pressure``: eqs. (4)-(5) with the valve,
``sensor``: the measurement), whether it is free by default, its bounds, the scale of the
optimizer's variable (a typical magnitude: the fits work on value / x_scale) and the
excitation that separates it from the others (quoted in the fit report's warnings).

``valve.transport_delay_samples`` is an integer: it is not a row but chosen from
:data:`DELAY_GRID` by the pressure fit. ``position_offset`` is no axis parameter: the
position sensor reads y + offset; it is reported, not written into the params file.
"""
import dataclasses
from dataclasses import dataclass

from pneumatic_plant.model import PARAMETER_NAMES, AxisParameters


@dataclass(frozen=True)
class Parameter:
    """One identifiable parameter (a row of :data:`TABLE`)."""

    key: str            # config/axis.yaml key ('model.mass'), or 'position_offset'
    symbol: str
    unit: str
    stage: str          # 'motion' | 'pressure' | 'sensor'
    free: bool          # free by default
    lower: float        # bounds, in the unit
    upper: float
    x_scale: float      # typical magnitude: the optimizer's variable is value / x_scale
    advice: str         # the excitation that separates it

    @property
    def field(self) -> str | None:
        """The AxisParameters field of the key (None for ``position_offset``)."""
        return FIELDS.get(self.key)


TABLE = (
    Parameter('model.mass', 'M', 'kg', 'motion', True, 0.1, 200.0, 5.0,
              'accelerations: a multisine reaching a few Hz over the stroke (M multiplies '
              'd2y/dt2 in eq. 3)'),
    Parameter('model.viscous_friction', 'B', 'N s/m', 'motion', True, 0.0, 1.0e4, 200.0,
              'a wide range of velocities, slow and fast strokes (B dy grows with speed, '
              'Coulomb friction does not)'),
    Parameter('model.coulomb_friction', 'F_c', 'N', 'motion', True, 0.0, 1.0e3, 20.0,
              'slow motion and velocity reversals (F_c is the friction left at small |dy|)'),
    Parameter('model.stribeck_friction', 'F_s', 'N', 'motion', False, 0.0, 1.0e3, 20.0,
              'motion slower than model.stribeck_velocity, many reversals'),
    Parameter('valve.conductance_max', 'C_max', 'm^3/(s Pa)', 'pressure', True, 1.0e-9,
              1.0e-5, 1.0e-7,
              'choked filling of chamber 1 (V > 0) at several voltages: the flow is '
              'C_max rho0 p_s (V - dead zone) / voltage_max'),
    Parameter('valve.negative_conductance_ratio', 'C_-/C_+', '1', 'pressure', True, 0.1,
              10.0, 1.0, 'the valve opened both ways by similar voltages (V < 0 fills '
              'chamber 2)'),
    Parameter('model.critical_pressure_ratio', 'b', '1', 'pressure', True, 0.1, 0.9, 0.5,
              'chamber pressures on both sides of b times the upstream pressure: filling '
              'up to near p_s and exhausting down to near p_atm (with choked flow only, b '
              'trades with C_max)'),
    Parameter('valve.dead_zone', 'dz', 'V', 'pressure', True, 0.0, 3.0, 0.3,
              'small commands of both signs around 0 V, e.g. the dither at a held '
              'position (a gain error trades with dz when |V| never comes near it)'),
    Parameter('valve.spool_time_constant', 'tau', 's', 'pressure', True, 0.0, 0.1, 5.0e-3,
              'fast command steps: a dither switching every few periods (tau shows in '
              'the pressure rate just after a step)'),
    Parameter('model.dead_volume_1', 'V10', 'm^3', 'pressure', True, 1.0e-7, 1.0e-3, 1.5e-5,
              'motion near y = 0, where V10 is a large share of chamber 1\'s volume'),
    Parameter('model.dead_volume_2', 'V20', 'm^3', 'pressure', True, 1.0e-7, 1.0e-3, 1.5e-5,
              'motion near y = L, where V20 is a large share of chamber 2\'s volume'),
    Parameter('model.supply_pressure', 'p_s', 'Pa', 'pressure', True, 1.2e5, 2.0e6, 6.0e5,
              'the valve held open long enough that a chamber nears the supply pressure '
              '(the filling goes subsonic); with choked flow only, p_s trades with C_max'),
    Parameter('model.leakage_conductance', 'k', 'kg/(s Pa)', 'pressure', False, 0.0, 1.0e-7,
              1.0e-9, 'a position held with the valve closed while the pressures differ '
              '(they then equalise through the leak)'),
    Parameter('position_offset', 'y_0', 'm', 'sensor', False, -0.1, 0.1, 1.0e-3,
              'an end stop touched at y = 0 or y = L (otherwise the offset trades with '
              'the dead volumes)'),
)

#: Key -> row.
BY_KEY = {row.key: row for row in TABLE}
#: Axis key -> AxisParameters field, for the rows that are axis parameters.
FIELDS = {key: field for field, key in PARAMETER_NAMES.items()
          if any(row.key == key for row in TABLE) or key == 'valve.transport_delay_samples'}
#: The keys free by default.
DEFAULT_FREE = tuple(row.key for row in TABLE if row.free)
#: The integer parameter the pressure fit chooses from a grid, and the grid (periods).
DELAY_KEY = 'valve.transport_delay_samples'
DELAY_GRID = (0, 1, 2, 3)
#: Above these the report warns: |correlation| of two estimates, relative standard error.
CORRELATION_LIMIT = 0.95
RELATIVE_SE_LIMIT = 0.30


def rows(keys) -> tuple:
    """The rows of ``keys`` in table order; an unknown key raises ValueError naming it."""
    unknown = sorted(set(keys) - set(BY_KEY))
    if unknown:
        raise ValueError(f'unknown parameter {unknown[0]} (identifiable: '
                         f'{", ".join(BY_KEY)})')
    return tuple(row for row in TABLE if row.key in set(keys))


def apply(base: AxisParameters, values: dict) -> tuple[AxisParameters, float]:
    """(``base`` with the axis parameters of ``values`` {key: value} replaced, the position
    offset in m: ``values['position_offset']``, 0 when absent). Not validated here."""
    replaced = {FIELDS[key]: (int(value) if key == DELAY_KEY else float(value))
                for key, value in values.items() if key in FIELDS}
    return dataclasses.replace(base, **replaced), float(values.get('position_offset', 0.0))


def value_of(base: AxisParameters, key: str) -> float:
    """The value of ``key`` in ``base`` (0 for the position offset, which it has not)."""
    return float(getattr(base, FIELDS[key])) if key in FIELDS else 0.0
