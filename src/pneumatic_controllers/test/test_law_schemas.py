"""Each paper law's parameters described once (issue 12, item 4): the schema its factory
carries (``from_parameters.SCHEMA``, laws.schema), which agrees with config/nodes.yaml and
with the law's own validation; the node's schema joins it to controller.* and the axis."""
import math

import pytest

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers import controller_settings, feedback_linearization, laws, pid, \
    profiles, sliding_mode
from pneumatic_plant.axis_schema import AXIS_SCHEMA

PAPER_LAWS = {'pid': pid, 'fl': feedback_linearization, 'smc': sliding_mode}


@pytest.mark.parametrize('name', sorted(PAPER_LAWS))
def test_each_paper_law_carries_its_schema_and_config_sets_every_name(name):
    factory = laws.load(name)
    schema = laws.schema(factory)
    assert schema is PAPER_LAWS[name].SCHEMA
    values = load_parameters(laws.section(name))
    assert set(schema.names()) <= set(values), set(schema.names()) - set(values)
    schema.validate(values)
    assert all(param.description for param in schema)


def _just_outside(param):
    """A value of ``param`` that its own lower bound refuses, or None when it has none."""
    lower = param._lower()
    if lower is None:
        return None
    return lower[0] if not lower[1] else lower[0] - 1.0


@pytest.mark.parametrize('name, param', [
    (name, param) for name in sorted(PAPER_LAWS) for param in PAPER_LAWS[name].SCHEMA
    if param.type == 'double' and param._lower() is not None])
def test_a_value_the_schema_refuses_the_law_refuses_too_naming_it(name, param):
    """The schema checks each value at start (before the node declares it); the law's
    factory checks the whole set on every change: both must refuse the same values."""
    values = load_parameters(laws.section(name))
    if name == 'fl' and param.name in ('k_a', 'k_v', 'k_y'):
        values.update({'k_a': 206.0, 'k_v': 11200.0, 'k_y': 60000.0})  # direct gains
    bad = _just_outside(param)
    with pytest.raises(ConfigError, match=f'"{param.name}"'):
        param.check(bad)
    with pytest.raises(ConfigError, match=f'"{param.name}"'):
        laws.build(name, dict(values, **{param.name: bad}))


@pytest.mark.parametrize('name', sorted(PAPER_LAWS))
def test_a_non_finite_gain_is_refused_by_schema_and_law(name):
    values = load_parameters(laws.section(name))
    for param in PAPER_LAWS[name].SCHEMA:
        if param.type != 'double':
            continue
        with pytest.raises(ConfigError, match=f'"{param.name}"'):
            param.check(math.inf)
        with pytest.raises(ConfigError, match=f'"{param.name}"'):
            laws.build(name, dict(values, **{param.name: math.inf}))


def test_the_node_declares_the_laws_schema_beside_controller_and_axis_when_it_has_one():
    schema = controller_settings.node_schema(laws.load('smc'))
    assert set(sliding_mode.SCHEMA.names()) <= set(schema.names())
    assert set(AXIS_SCHEMA.names()) <= set(schema.names())
    assert 'controller.velocity_source' in schema and 'executor' in schema


def test_a_law_without_a_schema_is_declared_as_before():
    def factory(values):
        raise AssertionError('not called')
    assert laws.schema(factory) is None
    assert controller_settings.node_schema(factory) is controller_settings.SCHEMA


def test_a_laws_schema_that_is_no_schema_or_describes_a_shared_name_is_refused():
    def factory(values):
        raise AssertionError('not called')
    factory.SCHEMA = {'k_p': 'double'}
    with pytest.raises(ConfigError, match='its SCHEMA is a dict, not a pneumatic_common'):
        laws.schema(factory)
    factory.SCHEMA = Schema(Param('k_p', 'double', 'gain', 'V/m'),
                            Param('model.mass', 'double', 'mass again', 'kg'))
    with pytest.raises(ConfigError, match='describes model.mass, which every controller'):
        controller_settings.node_schema(factory)


def test_the_profile_schema_names_the_profiles_there_are():
    assert profiles.SCHEMA['profile'].one_of == tuple(sorted(profiles.PROFILES))


def test_an_integer_is_taken_for_a_profiles_double_and_gives_the_same_float():
    values = load_parameters('reference_node')
    as_int = profiles.from_parameters(dict(values, sine_frequency=1, sine_bias=0))
    assert as_int.frequency == 1.0 and isinstance(as_int.frequency, float)
    assert as_int.evaluate(0.3) == profiles.Sine(0.15, 1.0, 0.0).evaluate(0.3)
