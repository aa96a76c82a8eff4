"""The sensor calibration parameters (calibration.*): described once (CALIBRATION_SCHEMA,
part of driver_node's schema) and validated by SensorCalibration."""
import math

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_plant.device_calibration import CALIBRATION_SCHEMA, SensorCalibration
from pneumatic_plant.driver_settings import SCHEMA as DRIVER_SCHEMA
from pneumatic_plant.model import AxisParameters


def test_the_six_calibration_parameters_are_described_with_units_in_the_drivers_schema():
    units = {p.name: p.unit for p in CALIBRATION_SCHEMA}
    assert units == {'calibration.position_scale': 'm/count',
                     'calibration.position_offset': 'm',
                     'calibration.pressure_1_scale': 'Pa/count',
                     'calibration.pressure_1_offset': 'Pa',
                     'calibration.pressure_2_scale': 'Pa/count',
                     'calibration.pressure_2_offset': 'Pa'}
    assert set(CALIBRATION_SCHEMA.names()) <= set(DRIVER_SCHEMA.names())
    for node in ('driver_node', 'device_emulator'):      # the same names in both sections
        CALIBRATION_SCHEMA.validate(load_parameters(node))


@pytest.mark.parametrize('name, value', [
    ('calibration.position_scale', math.nan), ('calibration.pressure_2_offset', math.inf),
    ('calibration.pressure_1_scale', 0.0)])
def test_a_bad_calibration_is_refused_naming_it(name, value):
    values = dict(load_parameters('driver_node'), **{name: value})
    with pytest.raises(ConfigError, match=f'^parameter "{name}" = '):
        SensorCalibration.from_parameters(values, AxisParameters.from_parameters(values))
    if math.isfinite(value):       # non-zero is the sensor's rule, not a range
        CALIBRATION_SCHEMA[name].check(value)
    else:
        with pytest.raises(ConfigError, match='must be finite'):
            CALIBRATION_SCHEMA[name].check(value)
