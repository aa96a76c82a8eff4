"""The axis parameters of config/axis.yaml described once (:data:`AXIS_SCHEMA`): names,
units, ranges. :class:`pneumatic_plant.model.AxisParameters` holds and validates the values."""
from pneumatic_common.parameter_schema import Param, Schema


def _axis(name, description, unit='', **bounds):
    return Param(name, 'double', description, unit, **bounds)


#: The axis parameters (config/axis.yaml), described once: every node that declares the
#: axis (plant, driver, device emulator, controllers, evaluator) declares them with these
#: descriptors. Each value must also be finite (checked first, :meth:`AxisParameters.validate`)
#: and obey the rules between values written there (p_atm < p_s, A2 <= A1, the initial
#: state inside the stroke and the pressure range, b < laminar ratio). A running node takes
#: a change of any of them: the plant from its next step, the driver, controllers and laws
#: rebuilt from the whole set (the evaluator keeps valve.* read-only: the bag records them).
AXIS_SCHEMA = Schema(
    _axis('model.piston_area_1', 'A1, piston area of chamber 1', 'm^2', gt=0.0),
    _axis('model.piston_area_2', 'A2, piston area of chamber 2 (rod side); at most A1',
          'm^2', gt=0.0),
    _axis('model.mass', 'M, moving mass', 'kg', gt=0.0),
    _axis('model.atmospheric_pressure', 'p_atm, atmospheric pressure (absolute)', 'Pa',
          gt=0.0),
    _axis('model.viscous_friction', 'B, viscous friction coefficient (F = B dy)', 'N s/m',
          gt_eq=0.0),
    _axis('model.coulomb_friction', 'Coulomb friction force; 0 = off', 'N', gt_eq=0.0),
    _axis('model.stribeck_friction', 'Stribeck breakaway force above Coulomb; 0 = off', 'N',
          gt_eq=0.0),
    _axis('model.stribeck_velocity', 'Stribeck velocity', 'm/s', gt=0.0),
    _axis('model.friction_smoothing_velocity', 'tanh width that smooths sign(dy) of the '
          'Coulomb and Stribeck terms', 'm/s', gt=0.0),
    _axis('model.adiabatic_index', 'gamma, ratio of specific heats (1 = isothermal)',
          gt_eq=1.0),
    _axis('model.dead_volume_1', 'V10, dead volume of chamber 1, tubes included', 'm^3',
          gt=0.0),
    _axis('model.dead_volume_2', 'V20, dead volume of chamber 2, tubes included', 'm^3',
          gt=0.0),
    _axis('model.stroke', 'L, cylinder stroke', 'm', gt=0.0),
    _axis('model.gas_constant', 'R, specific gas constant of air', 'J/(kg K)', gt=0.0),
    _axis('model.temperature', 'T, air temperature', 'K', gt=0.0),
    _axis('model.air_density', 'rho0, air density at the reference conditions of the '
          'valve\'s conductance', 'kg/m^3', gt=0.0),
    _axis('model.supply_pressure', 'p_s, supply pressure (absolute); above p_atm', 'Pa',
          gt=0.0),
    _axis('model.critical_pressure_ratio', 'b, ISO 6358 critical pressure ratio', gt=0.0,
          lt=1.0),
    _axis('model.laminar_pressure_ratio', 'pressure ratio above which the flow is linear '
          '(laminar); between b and 1', gt=0.0, lt=1.0),
    _axis('model.end_stop_stiffness', 'contact stiffness of the end stops at y = 0 and '
          'y = L', 'N/m', gt=0.0),
    _axis('model.end_stop_damping', 'contact damping of the end stops', 'N s/m', gt_eq=0.0),
    _axis('model.end_stop_damping_depth', 'penetration over which the end-stop damping '
          'ramps in', 'm', gt=0.0),
    _axis('model.initial_position', 'piston position at the start and after a reset; in '
          '[0, L]', 'm', gt_eq=0.0),
    _axis('model.initial_velocity', 'piston velocity at the start and after a reset', 'm/s'),
    _axis('model.initial_pressure_1', 'chamber 1 pressure (absolute) at the start and after '
          'a reset; in [p_atm, p_s]', 'Pa', gt=0.0),
    _axis('model.initial_pressure_2', 'chamber 2 pressure (absolute) at the start and after '
          'a reset; in [p_atm, p_s]', 'Pa', gt=0.0),
    _axis('valve.voltage_max', 'the valve\'s command range is [-voltage_max, voltage_max]',
          'V', gt=0.0),
    _axis('valve.conductance_max', 'C_max, the paper\'s u (sonic conductance) at '
          '+voltage_max', 'm^3/(s Pa)', gt=0.0),
    # The effects of a real axis (docs/model.md), each off at its default.
    _axis('valve.dead_zone', 'valve dead zone: |V| <= dead_zone gives no flow, a larger '
          '|V| acts as |V| - dead_zone; below voltage_max; 0 = off', 'V', gt_eq=0.0),
    _axis('valve.spool_time_constant', 'first-order lag of the spool, updated once per '
          'period; 0 = off', 's', gt_eq=0.0),
    _axis('valve.negative_conductance_ratio', 'C_max for V < 0 (chamber 2 to supply) per '
          'C_max for V > 0; 1 = symmetric', gt=0.0),
    Param('valve.transport_delay_samples', 'int', 'periods between a sample and the '
          'command answering it taking effect; 0 = off', 'periods', gt_eq=0),
    _axis('model.leakage_conductance', 'k, leak past the piston: k (p1 - p2) flows from '
          'chamber 1 to chamber 2; 0 = off', 'kg/(s Pa)', gt_eq=0.0),
    _axis('sensor.position_noise', 'standard deviation of the Gaussian noise on the '
          'measured position; 0 = off', 'm', gt_eq=0.0),
    _axis('sensor.pressure_noise', 'standard deviation of the Gaussian noise on each '
          'measured pressure; 0 = off', 'Pa', gt_eq=0.0),
    _axis('sensor.position_resolution', 'quantisation step of the measured position; '
          '0 = off', 'm', gt_eq=0.0),
    _axis('sensor.pressure_resolution', 'quantisation step of each measured pressure; '
          '0 = off', 'Pa', gt_eq=0.0),
)
