"""The controller.* parameters are checked by their schema (controller_settings.SCHEMA)."""
import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers.controller_settings import CONTROLLER_PARAMETERS, SCHEMA


@pytest.mark.parametrize('name, value', [
    ('controller.velocity_source', 'encoder'),
    ('controller.velocity_filter_cutoff', 0.0),
    ('controller.velocity_filter_cutoff', 'fast'),
])
def test_a_bad_velocity_setting_names_itself(name, value):
    values = dict(load_parameters('smc_node'), **{name: value})
    with pytest.raises(ConfigError, match=f'"{name}"'):
        SCHEMA.validate(values, CONTROLLER_PARAMETERS)


def test_the_configured_controller_settings_pass():
    SCHEMA.validate(load_parameters('smc_node'), CONTROLLER_PARAMETERS)
