"""Parameter schemas: each node's parameters described once, in the spirit of
generate_parameter_library (its YAML keys: ``type``, ``description``, ``read_only``,
``validation: bounds<> gt<> gt_eq<> lt<> lt_eq<> one_of<>``), as Python tables. ROS-free.

A :class:`Param` names one parameter's type, description, unit, bounds or allowed values
and whether it is read-only. From it come

* the ``rcl_interfaces/ParameterDescriptor`` the node declares it with
  (:meth:`Param.descriptor`): description with the unit, ``read_only``,
  ``FloatingPointRange`` / ``IntegerRange`` spanning the bounds (inclusive, as ROS defines
  them; an exclusive bound is stated exactly in ``additional_constraints``), so
  ``ros2 param describe`` shows them;
* the validation (:meth:`Param.check`, :meth:`Schema.validate`): one-line ConfigError
  messages naming the parameter (``parameter "rate_hz" = 0.0: must be in (0, 10000] Hz``).

Types follow issue 10's rule: an integer is taken for a ``double`` (2 -> 2.0); a double is
not an ``int`` (``-p lockstep_subscribers:=1.5`` is an error); a ``bool`` may be given as
the text ``true``/``false``. The value itself comes from config/ (nodes.yaml, axis.yaml)
as before; a Param's ``default`` is used only for a parameter config/ does not set. Rules
between parameters (``deadline_busy_wait <= deadline_spin_margin``) stay code beside the
table, as generate_parameter_library's custom validators do.
"""
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from .params import ConfigError, require

#: Schema type name -> Python kind given to :func:`pneumatic_common.params.require`.
TYPES = {'double': float, 'int': int, 'string': str, 'bool': bool}
_INT64 = (-2 ** 63, 2 ** 63 - 1)


@dataclass(frozen=True)
class Param:
    """One parameter: ``type`` is ``double``, ``int``, ``string`` or ``bool``; ``unit`` as
    shown after numbers (``s``, ``Hz``); ``bounds`` = (lower, upper), inclusive; ``gt``,
    ``gt_eq``, ``lt``, ``lt_eq`` one-sided bounds; ``finite``: NaN and inf refused;
    ``one_of``: the allowed values; ``default``: the value when config/ sets none."""

    name: str
    type: str
    description: str
    unit: str = ''
    bounds: tuple | None = None
    gt: float | None = None
    gt_eq: float | None = None
    lt: float | None = None
    lt_eq: float | None = None
    finite: bool = False
    one_of: tuple = ()
    read_only: bool = False
    default: Any = None

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f'parameter "{self.name}": type {self.type!r} is not one of '
                             + ', '.join(TYPES))
        if self.bounds is not None and (self.gt_eq is not None or self.lt_eq is not None):
            raise ValueError(f'parameter "{self.name}": bounds and gt_eq/lt_eq together')

    # -- the rule -----------------------------------------------------------------------
    def _lower(self):
        """(value, inclusive) of the lower bound, or None."""
        if self.bounds is not None:
            return self.bounds[0], True
        if self.gt is not None:
            return self.gt, False
        return None if self.gt_eq is None else (self.gt_eq, True)

    def _upper(self):
        if self.bounds is not None:
            return self.bounds[1], True
        if self.lt is not None:
            return self.lt, False
        return None if self.lt_eq is None else (self.lt_eq, True)

    def rule(self) -> str:
        """What a valid value is, in words (``in (0, 10000] Hz``, ``one of a, b``), or ''."""
        if self.one_of:
            return 'one of ' + ', '.join(str(v) for v in self.one_of)
        lower, upper = self._lower(), self._upper()
        unit = f' {self.unit}' if self.unit else ''
        finite = 'finite and ' if self.finite else ''
        if lower and upper:
            return (f'{finite}in {"[" if lower[1] else "("}{lower[0]:g}, '
                    f'{upper[0]:g}{"]" if upper[1] else ")"}{unit}')
        if lower:
            return f'{finite}{">=" if lower[1] else ">"} {lower[0]:g}{unit}'
        if upper:
            return f'{finite}{"<=" if upper[1] else "<"} {upper[0]:g}{unit}'
        return 'finite' if self.finite else ''

    def _satisfied(self, value) -> bool:
        if self.one_of:
            return value in self.one_of
        if self.finite and not math.isfinite(value):
            return False
        lower, upper = self._lower(), self._upper()
        if lower and not (value >= lower[0] if lower[1] else value > lower[0]):
            return False
        if upper and not (value <= upper[0] if upper[1] else value < upper[0]):
            return False
        return True

    def check(self, value):
        """``value`` as this parameter's type (an integer as a float for a ``double``),
        or ConfigError: ``parameter "name" = value is not a float`` / ``...: must be RULE``."""
        typed = require({self.name: value}, self.name, TYPES[self.type])
        if self.type != 'bool' and not self._satisfied(typed):
            raise ConfigError(f'parameter "{self.name}" = {typed!r}: must be {self.rule()}')
        return typed

    # -- the descriptor -----------------------------------------------------------------
    def descriptor(self, read_only: bool = False):
        """The ParameterDescriptor to declare this parameter with. ``dynamic_typing`` stays
        on, so that an integer can be given for a double; :meth:`check` decides the type.
        ``read_only`` (or the Param's own) makes it settable at start only."""
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
        unit = f' [{self.unit}]' if self.unit else ''
        rule = self.rule()
        descriptor = ParameterDescriptor(
            name=self.name, description=self.description + unit,
            additional_constraints=f'{self.type}{", " + rule if rule else ""}',
            read_only=self.read_only or read_only, dynamic_typing=True)
        lower, upper = self._lower(), self._upper()
        if lower is None and upper is None:
            return descriptor
        if self.type == 'double':
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lower[0]) if lower else -math.inf,
                to_value=float(upper[0]) if upper else math.inf, step=0.0)]
        elif self.type == 'int':
            descriptor.integer_range = [IntegerRange(
                from_value=math.ceil(lower[0]) if lower else _INT64[0],
                to_value=math.floor(upper[0]) if upper else _INT64[1], step=0)]
        return descriptor


class Schema:
    """An ordered table of :class:`Param`; ``a + b`` joins two (a name only once)."""

    def __init__(self, *params: Param):
        self.params = {}
        for param in params:
            if param.name in self.params:
                raise ValueError(f'parameter "{param.name}" described twice')
            self.params[param.name] = param

    def __add__(self, other: 'Schema') -> 'Schema':
        return Schema(*self.params.values(), *other.params.values())

    def __contains__(self, name: str) -> bool:
        return name in self.params

    def __getitem__(self, name: str) -> Param:
        return self.params[name]

    def __iter__(self):
        return iter(self.params.values())

    def names(self) -> tuple:
        return tuple(self.params)

    def read_only(self) -> tuple:
        """Names of the read-only parameters."""
        return tuple(p.name for p in self if p.read_only)

    def defaults(self) -> dict:
        """{name: default} of the Params that carry one (for names config/ does not set)."""
        return {p.name: p.default for p in self if p.default is not None}

    def validate(self, values: Mapping[str, Any], names: Iterable[str] | None = None) -> dict:
        """{name: typed value} of every Param (or of ``names``), each checked; the first
        value that is missing or unusable raises ConfigError naming it."""
        checked = {}
        for name in self.params if names is None else names:
            if name not in values:
                raise ConfigError(f'parameter "{name}" is not set')
            checked[name] = self.params[name].check(values[name])
        return checked
