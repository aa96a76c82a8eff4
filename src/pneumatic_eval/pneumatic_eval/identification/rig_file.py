"""The params file of an identified axis, in config/axis.yaml's format.

``/**: ros__parameters: {model: ..., valve: ..., sensor: ...}`` with EVERY axis parameter
(AxisParameters' fields, each under its section of ``pneumatic_plant.model.PARAMETER_NAMES``):
the base values kept, the estimates replaced, each estimate with a comment giving its
standard error and the bags it was identified from. So the file alone is a complete axis,
and it also works as a later ``--params-file`` over config/axis.yaml. Floats are written
with a decimal point (a ROS double parameter refuses an integer), the transport delay as an
integer. The position sensor's offset is no axis parameter: a comment at the top gives it.
"""
from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

from pneumatic_common.params import load_parameters
from pneumatic_plant.model import PARAMETER_NAMES, AxisParameters

SECTIONS = ('model', 'valve', 'sensor')


def yaml_float(value: float) -> str:
    """``value`` as a YAML float that rcl and PyYAML both read as a double (a '.' in the
    mantissa: 300.0, 1.0e-05; repr's digits, so the value reads back exactly)."""
    text = repr(float(value))
    if not math.isfinite(value):
        raise ValueError(f'cannot write the non-finite value {value!r}')
    mantissa, _, exponent = text.partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return mantissa + ('e' + exponent if exponent else '')


def render(params: AxisParameters, comments: dict, header: list[str]) -> str:
    """The file's text: ``comments`` {axis key: comment} on the estimated lines,
    ``header`` lines at the top (each written as a comment)."""
    lines = [f'# {line}' for line in header] + ['/**:', '  ros__parameters:']
    for section in SECTIONS:
        lines.append(f'    {section}:')
        for f in fields(AxisParameters):
            key = PARAMETER_NAMES[f.name]
            if not key.startswith(section + '.'):
                continue
            value = getattr(params, f.name)
            text = str(int(value)) if f.type is int else yaml_float(value)
            comment = f'  # {comments[key]}' if key in comments else ''
            lines.append(f'      {f.name}: {text}{comment}')
    return '\n'.join(lines) + '\n'


def write(path, params: AxisParameters, estimates: dict, errors: dict, sources,
          offset: float | None = None) -> Path:
    """Write the params file of ``params`` (the base with the estimates in) to ``path``;
    ``estimates`` and ``errors`` {key: value} give the comments, ``sources`` the bags.
    Read back and validated (AxisParameters.from_parameters) before returning."""
    names = ', '.join(Path(s).name for s in sources)
    comments = {}
    for key, value in estimates.items():
        se = errors.get(key)
        comments[key] = (f'identified from {names}' if se is None or not math.isfinite(se)
                         else f'identified from {names}: +/- {se:.3g} (standard error)')
    header = [f'Axis parameters identified by pneumatic_eval identify from {names}.',
              'Every axis parameter is here; the identified ones carry a comment. Use with',
              '--params-file (ros2 run ... --ros-args --params-file THIS) or any offline '
              'tool\'s --params-file.']
    if offset is not None:
        header.append(f'The position sensor reads y + {offset:.6g} m (offset identified, '
                      'not an axis parameter: correct the sensor\'s calibration).')
    path = Path(path)
    path.write_text(render(params, comments, header))
    AxisParameters.from_parameters(load_parameters('plant_node', [path]))
    return path
