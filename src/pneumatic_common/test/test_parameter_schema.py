"""Parameter schemas (pneumatic_common.parameter_schema): descriptors, types, ranges."""
import math

import pytest

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError

RATE = Param('rate_hz', 'double', 'sample rate', 'Hz', gt=0.0, lt_eq=10000.0, read_only=True)
COUNT = Param('subscribers', 'int', 'how many', gt_eq=0)
MODE = Param('mode', 'string', 'the mode', one_of=('realtime', 'lockstep'))
FLAG = Param('flag', 'bool', 'a switch')
TIMEOUT = Param('timeout', 'double', 'a time', 's', gt=0.0, finite=True)


def test_the_descriptor_carries_description_unit_range_and_read_only():
    descriptor = RATE.descriptor()
    assert descriptor.name == 'rate_hz'
    assert descriptor.description == 'sample rate [Hz]'
    assert descriptor.read_only and descriptor.dynamic_typing   # int for double: dynamic
    assert descriptor.additional_constraints == 'double, in (0, 10000] Hz'
    (span,) = descriptor.floating_point_range
    assert (span.from_value, span.to_value, span.step) == (0.0, 10000.0, 0.0)
    assert not descriptor.integer_range


def test_an_integer_range_spans_the_bounds_and_one_side_open_is_int64():
    (span,) = COUNT.descriptor().integer_range
    assert (span.from_value, span.to_value, span.step) == (0, 2 ** 63 - 1, 0)
    assert not COUNT.descriptor().floating_point_range
    assert not COUNT.descriptor().read_only
    (span,) = Param('p', 'int', 'port', bounds=(1, 65535)).descriptor().integer_range
    assert (span.from_value, span.to_value) == (1, 65535)
    (span,) = TIMEOUT.descriptor().floating_point_range
    assert (span.from_value, span.to_value) == (0.0, math.inf)


def test_no_range_without_bounds_and_read_only_can_come_from_the_node():
    descriptor = MODE.descriptor(read_only=True)
    assert not descriptor.floating_point_range and not descriptor.integer_range
    assert descriptor.read_only
    assert descriptor.additional_constraints == 'string, one of realtime, lockstep'


def test_an_integer_is_taken_for_a_double():
    value = RATE.check(500)
    assert value == 500.0 and isinstance(value, float)


@pytest.mark.parametrize('value, shown', [(1.5, '1.5'), (2.0, '2.0'), (True, 'True'),
                                          ('3', "'3'")])
def test_anything_but_an_integer_is_refused_for_an_int(value, shown):
    with pytest.raises(ConfigError, match=f'^parameter "subscribers" = {shown} is not an '
                                          'integer$'):
        COUNT.check(value)


@pytest.mark.parametrize('param, value, message', [
    (RATE, 0.0, 'parameter "rate_hz" = 0.0: must be in (0, 10000] Hz'),
    (RATE, 10000.5, 'parameter "rate_hz" = 10000.5: must be in (0, 10000] Hz'),
    (RATE, math.nan, 'parameter "rate_hz" = nan: must be in (0, 10000] Hz'),
    (RATE, 'fast', 'parameter "rate_hz" = \'fast\' is not a float'),
    (COUNT, -1, 'parameter "subscribers" = -1: must be >= 0'),
    (MODE, 'sometimes', 'parameter "mode" = \'sometimes\': must be one of realtime, lockstep'),
    (MODE, 5, 'parameter "mode" = 5 is not a string'),
    (FLAG, 1, 'parameter "flag" = 1 is not a bool'),
    (TIMEOUT, math.inf, 'parameter "timeout" = inf: must be finite and > 0 s'),
    (TIMEOUT, 0, 'parameter "timeout" = 0.0: must be finite and > 0 s'),
])
def test_a_bad_value_is_named_in_one_line(param, value, message):
    with pytest.raises(ConfigError) as error:
        param.check(value)
    assert str(error.value) == message


def test_bounds_are_inclusive_and_the_edges_pass():
    port = Param('port', 'int', 'a port', bounds=(1, 65535))
    assert port.check(1) == 1 and port.check(65535) == 65535
    assert RATE.check(10000.0) == 10000.0
    assert COUNT.check(0) == 0
    assert FLAG.check('true') is True and FLAG.check(False) is False


def test_a_schema_validates_a_value_set_and_names_what_is_missing():
    schema = Schema(RATE, COUNT, MODE)
    assert schema.validate({'rate_hz': 1000, 'subscribers': 1, 'mode': 'lockstep',
                            'other': 'ignored'}) == {
        'rate_hz': 1000.0, 'subscribers': 1, 'mode': 'lockstep'}
    with pytest.raises(ConfigError, match='^parameter "mode" is not set$'):
        schema.validate({'rate_hz': 1000.0, 'subscribers': 1})
    assert schema.validate({'mode': 'realtime'}, ['mode']) == {'mode': 'realtime'}
    assert schema.read_only() == ('rate_hz',)
    assert (schema + Schema(FLAG)).names() == ('rate_hz', 'subscribers', 'mode', 'flag')
    with pytest.raises(ValueError, match='"mode" described twice'):
        Schema(MODE, MODE)


def test_a_default_is_offered_only_for_params_that_carry_one():
    schema = Schema(RATE, Param('n', 'int', 'a count', default=3))
    assert schema.defaults() == {'n': 3}


def test_a_param_of_an_unknown_type_is_refused_where_it_is_written():
    with pytest.raises(ValueError, match='type \'float\''):
        Param('x', 'float', 'wrong type name')
