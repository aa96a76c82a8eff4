"""The plant's kernels for numba: the one module of the suite that imports it.

:func:`register` hands numba (``numba.extending.register_jitable``) the plant kernels of
:mod:`pneumatic_plant.rk4` (``simulator.advance`` and the rest), of
:mod:`pneumatic_plant.valve_dynamics` and of :mod:`pneumatic_plant.sensor_model`, and the
readable model functions the control laws call (:mod:`pneumatic_plant.model`), so that an
``@numba.njit`` function calling them compiles the SAME source the Python code runs;
:func:`as_tuple` gives the parameters as a NamedTuple with the fields of
:class:`~pneumatic_plant.model.AxisParameters`, which the readable functions read as they
read the dataclass (``params.mass``).

numba's on-disk cache goes to :func:`cache_directory`, never beside the sources in src/:
``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/pneumatic_axis/numba`` (``~/.cache``
when unset), in a sub-directory named by a digest of the numba version and of every source
file a kernel may be compiled from (the kernel modules of this package,
pneumatic_controllers, pneumatic_eval.fast_loop). numba checks only the time stamp of the
file that holds the cached function itself, not of the functions it calls, so a change to a
kernel would otherwise leave a stale compiled loop in the cache.
"""
import hashlib
import importlib.util
import os
from dataclasses import fields
from pathlib import Path
from typing import NamedTuple

from . import model, sensor_model, simulator, valve_dynamics

#: The readable model functions the laws may call (jitable: floats and ``params.<field>``).
MODEL_FUNCTIONS = (model.flow_function, model.orifice_flow, model.leakage_flow,
                   model.chamber_flows, model.chamber_volumes, model.pneumatic_force,
                   model.friction_force, model.end_stop_force, model.acceleration,
                   model.derivatives, model.flow_function_slope, model.valve_conductance,
                   model.valve_voltage, model.voltage_to_conductance,
                   model.conductance_to_voltage)
#: The plant's kernels.
KERNELS = (simulator.rhs, simulator.chamber_rate, simulator.advance, simulator.derivatives,
           valve_dynamics.dead_zone, valve_dynamics.dead_zone_inverse,
           valve_dynamics.spool_step, valve_dynamics.valve_step,
           valve_dynamics.delay_buffer, valve_dynamics.delay_step,
           sensor_model.quantise, sensor_model.measure)

#: :class:`~pneumatic_plant.model.AxisParameters` as a NamedTuple (same fields, same order).
AxisTuple = NamedTuple('AxisTuple', [(f.name, f.type) for f in fields(model.AxisParameters)])

_registered = False


def as_tuple(params: model.AxisParameters) -> AxisTuple:
    """``params`` as an :data:`AxisTuple` (floats, and the delay as an int)."""
    return AxisTuple(*(f.type(getattr(params, f.name)) for f in fields(model.AxisParameters)))


def _source_files():
    """Every source file a compiled kernel may come from (sorted)."""
    here = Path(__file__).resolve().parent
    files = [here / f'{name}.py' for name in ('model', 'rk4', 'simulator', 'valve_dynamics',
                                              'sensor_model', 'compiled')]
    for name in ('pneumatic_controllers', 'pneumatic_eval.fast_loop'):
        try:
            spec = importlib.util.find_spec(name)
        except ImportError:
            spec = None
        if spec is None or spec.origin is None:
            continue
        origin = Path(spec.origin).resolve()
        files += sorted(origin.parent.glob('*.py')) if origin.name == '__init__.py' else [origin]
    return files


def cache_directory() -> Path:
    """Where numba caches compiled code: a digest-named directory under
    ``$NUMBA_CACHE_DIR`` or ``$XDG_CACHE_HOME/pneumatic_axis/numba`` (module docstring)."""
    base = os.environ.get('NUMBA_CACHE_DIR') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache'),
        'pneumatic_axis', 'numba')
    from numba import __version__
    digest = hashlib.sha256(__version__.encode())
    for path in _source_files():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return Path(base) / digest.hexdigest()[:16]


def register() -> None:
    """Register every kernel and model function with numba (once per process; later calls
    do nothing) and point numba's cache at :func:`cache_directory`."""
    global _registered
    if _registered:
        return
    import numba
    from numba.extending import register_jitable
    numba.config.CACHE_DIR = str(cache_directory())
    for function in MODEL_FUNCTIONS + KERNELS:
        register_jitable(function)
    _registered = True
