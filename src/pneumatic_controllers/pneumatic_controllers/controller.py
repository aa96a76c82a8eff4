"""What the three control laws share (ROS-free): the update contract and output limits.

Every controller has ``update(sample, reference, dt) -> (voltage, terms)``:

* ``sample`` = (y m, dy m/s, p1 Pa, p2 Pa), one measured state (eq. 1);
* ``reference`` = (y_d m, dy_d m/s, ddy_d m/s^2, dddy_d m/s^3) at the sample's stamp;
* ``dt`` = s since the previous sample (0 for the first);
* ``voltage`` = valve command in V, within the output limits;
* ``terms`` = {name: value} of the law's internal quantities (``TERM_NAMES``), plus
  ``invalid`` (1.0 when the inputs or the result were not finite) and ``saturated``.

A non-finite input or result never reaches the valve: ``update`` then returns 0 V, the
``invalid`` flag, and leaves the controller's memory (for example the PID integral) as it
was. ``reset()`` forgets all memory.

**Preview.** A law that needs the reference ahead (a predictive law) declares it with
``PREVIEW = (points, spacing_s)`` (or overrides :meth:`Controller.preview`). The node then
calls ``update(sample, reference, dt, preview)`` with ``preview`` = the ``points`` tuples
(y_d, dy_d, ddy_d, dddy_d) at stamp + k * spacing_s, k = 0 .. points - 1 (``preview[0]`` is
``reference``), and the law implements ``_update(sample, reference, dt, preview)``. A sample
is answered only once the reference covers its whole horizon. A law without a preview
(``PREVIEW = None``: the paper's three) is called exactly as before, without it.

**Fast kernel (optional).** A law may also expose its arithmetic as a pure function that
numba compiles from the same source, for pneumatic_eval.fast_loop: :meth:`Controller.fast_kernel`
returns a :class:`FastKernel`, or None (the default: such a law runs in the Python loop,
pneumatic_eval.closed_loop, only). The paper's three compute every ``_update`` through
their kernel, so the compiled and the Python path share one formula.
"""
import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any, NamedTuple

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, require


class FastKernel(NamedTuple):
    """A law's arithmetic as a numba-compilable pure function, and its current inputs.

    ``update(params, gains, memory, sample, reference, dt) -> (u, memory, terms)``: ``u``
    the valve voltage (V, within the law's output limits), the new memory, and ``terms``
    a tuple of floats in the order of :meth:`Controller.term_names` without ``invalid``
    (so ending with ``saturated``, 1.0 or 0.0). ``sample``, ``reference``, ``dt`` are
    those of :meth:`Controller.update`, always finite (the caller applies the invalid-input
    rule of the module docstring, as :meth:`Controller.update` does). ``update`` and every
    function in ``functions`` may use floats, ints, bools, tuples, NamedTuples, numpy
    arrays and the ``math`` module only (no dataclass, enum, dict, None checks, closures,
    ``*args``): numba.extending.register_jitable compiles them unchanged.

    The readable model functions of pneumatic_plant.model that a kernel calls with
    ``params`` are compiled too (pneumatic_plant.compiled.register); in compiled code
    ``params`` is pneumatic_plant.compiled.as_tuple(params), a NamedTuple with the field
    names of AxisParameters.
    """

    #: The pure update function (above).
    update: Callable
    #: The law's own model (pneumatic_plant.model.AxisParameters), or None when it has none.
    params: Any
    #: Gains, a NamedTuple or tuple of floats/ints/bools.
    gains: Any
    #: The law's memory now (a tuple; the initial memory after :meth:`Controller.reset`).
    memory: tuple
    #: The pure functions of this law's module the kernel calls, ``update`` first, for
    #: numba.extending.register_jitable (pneumatic_plant.model's are registered apart).
    functions: tuple


class Controller:
    """Base of the control laws; subclasses implement :meth:`_update` and may keep their
    memory in ``self._memory`` (an immutable value, restored after an invalid update)."""

    TERM_NAMES = ()
    #: None, or (points >= 1, spacing_s > 0): the reference over that horizon (see above).
    PREVIEW = None

    def __init__(self):
        self._memory = None
        self.reset()

    def reset(self):
        """Forget the memory of previous samples."""
        self._memory = None

    def _kernel_gains(self):
        """The gains as the law's kernel takes them (:meth:`_build_kernel_gains`), built
        again only when ``gains`` (or ``params``) has been replaced."""
        params, gains = getattr(self, 'params', None), self.gains
        cached = getattr(self, '_kernel_cache', None)
        if cached is None or cached[0] is not params or cached[1] is not gains:
            self._kernel_cache = cached = (params, gains, self._build_kernel_gains())
        return cached[2]

    def _build_kernel_gains(self):
        raise NotImplementedError

    def carry_memory_from(self, other):
        """Continue from ``other``'s memory (a parameter change swaps in a new controller
        of the same kind without losing, for example, the PID integral)."""
        if type(other) is type(self):
            self._memory = other._memory

    def term_names(self):
        """Names of the terms :meth:`update` returns, in a fixed order."""
        return tuple(self.TERM_NAMES) + ('saturated', 'invalid')

    def preview(self):
        """(points, spacing_s) of the reference this law needs ahead, or None."""
        return self.PREVIEW

    def fast_kernel(self) -> FastKernel | None:
        """This law as a :class:`FastKernel` (current gains and memory), or None: the
        default, a law that runs in the Python loop only."""
        return None

    def update(self, sample, reference, dt, preview=None):
        """Valve voltage (V) and internal terms for one sample; see the module docstring."""
        inputs = (*sample, *reference, dt)
        # One sum stands for nine isfinite() calls: it is NaN or inf when any value is
        # (or when finite values beyond ~1e307 overflow, which no axis reaches).
        if len(inputs) != 9 or not math.isfinite(sum(inputs)) or dt < 0.0:
            return 0.0, self._invalid_terms()
        if preview is not None:
            preview = tuple(tuple(point) for point in preview)
            if any(len(point) != 4 for point in preview) or \
                    not math.isfinite(sum(sum(point) for point in preview)):
                return 0.0, self._invalid_terms()
        saved = self._memory
        if preview is None:
            voltage, terms = self._update(tuple(sample), tuple(reference), float(dt))
        else:
            voltage, terms = self._update(tuple(sample), tuple(reference), float(dt), preview)
        if not math.isfinite(voltage + sum(terms.values())):
            self._memory = saved
            return 0.0, self._invalid_terms()
        terms['invalid'] = 0.0
        return voltage, terms

    def _invalid_terms(self):
        terms = {name: math.nan for name in self.term_names()}
        terms.update(saturated=0.0, invalid=1.0)
        return terms

    def _update(self, sample, reference, dt):
        raise NotImplementedError


def preview_grid(law):
    """``law``'s preview as (points, spacing_ns), spacing rounded to whole ns, or None;
    ConfigError naming the law when points is not an integer >= 1 or spacing not > 0 s."""
    preview = law.preview()
    if preview is None:
        return None
    name = type(law).__name__
    try:
        points, spacing = preview
    except (TypeError, ValueError):
        raise ConfigError(f'law {name}: preview {preview!r} is not (points, spacing_s)') from None
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ConfigError(f'law {name}: preview points = {points!r}: must be an integer >= 1')
    spacing_ns = round(spacing * 1e9) if isinstance(spacing, (int, float)) and \
        math.isfinite(spacing) else 0
    if spacing_ns < 1:
        raise ConfigError(f'law {name}: preview spacing = {spacing!r} s: must be > 0 s')
    return points, spacing_ns


def clamp(value, low, high):
    """``value`` limited to [low, high]."""
    return low if value < low else high if value > high else value


def read_gains(cls, values, renames=None):
    """``cls(**{field: values[parameter]})`` for a dataclass of floats; ``renames`` maps a
    field to its parameter name where they differ (``lambda_`` -> ``lambda``)."""
    renames = renames or {}
    kwargs = {}
    for f in fields(cls):
        name = renames.get(f.name, f.name)
        kind = f.type if f.type in (bool, str) else float
        kwargs[f.name] = require(values, name, kind)
    return cls(**kwargs)


def check_finite(gains, renames=None):
    """Raise ConfigError naming the first float field of ``gains`` that is not finite."""
    renames = renames or {}
    for f in fields(gains):
        value = getattr(gains, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f'parameter "{renames.get(f.name, f.name)}" = {value!r}: must be finite')


#: The output limits a law reads from its section (V), described once; a law's schema adds
#: them (``SCHEMA = Schema(...) + OUTPUT_LIMITS``) and checks them with
#: :func:`check_output_limits`.
OUTPUT_LIMITS = Schema(
    Param('u_clamp_min', 'double', 'lower output limit; below u_clamp_max, at least '
          '-valve.voltage_max', 'V', finite=True),
    Param('u_clamp_max', 'double', 'upper output limit; at most valve.voltage_max', 'V',
          finite=True),
)


def check_output_limits(low, high, voltage_max=None):
    """Validate the output limits u_clamp_min < u_clamp_max (V), within the valve range."""
    if not low < high:
        raise ConfigError(
            f'parameter "u_clamp_min" = {low!r}: must be below u_clamp_max = {high!r}')
    if voltage_max is not None:
        if low < -voltage_max:
            raise ConfigError(
                f'parameter "u_clamp_min" = {low!r}: below the valve range -{voltage_max} V')
        if high > voltage_max:
            raise ConfigError(
                f'parameter "u_clamp_max" = {high!r}: above the valve range {voltage_max} V')
