"""The drawn plant of each trial, reproducible from the spec's seed (ROS-free).

Trial ``i``'s random streams come from ``numpy.random.SeedSequence(seed, spawn_key=(i,))``,
which is exactly the ``i``-th child of ``SeedSequence(seed).spawn(...)``, built directly so
that it does not depend on how many children were spawned before (execution order, a
resumed study, a cluster's scheduling). Each drawn parameter has its own stream, the
grandchild ``spawn_key=(i, crc32(name))``: adding a distribution leaves the others' draws
as they were. The sensor noise of trial ``i`` is seeded by :func:`noise_seed` (the first
32-bit word of the trial's own SeedSequence state). The draw does not depend on the law or
the law model, so trial ``i`` is the same plant for every law: a paired comparison.

``grid`` parameters form a full factorial: the cells are ``itertools.product`` of the grid
parameters' values, the parameters in name order (the last one varies fastest); trial ``i``
takes cell ``i mod n_cells``. With ``trials_per_law`` a multiple of ``n_cells`` every cell
gets the same number of trials; the random parameters are drawn for every trial as usual.
"""
from __future__ import annotations

import itertools
import zlib
from collections.abc import Mapping

import numpy as np

from pneumatic_common.params import ConfigError
from pneumatic_plant.model import AxisParameters

from .spec import Distribution, Spec


def trial_sequence(seed: int, index: int) -> np.random.SeedSequence:
    """Trial ``index``'s SeedSequence: the ``index``-th child of SeedSequence(seed)."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


def noise_seed(seed: int, index: int) -> int:
    """The seed of trial ``index``'s sensor noise (0 .. 2^32 - 1)."""
    return int(trial_sequence(seed, index).generate_state(1, np.uint32)[0])


def _stream(seed: int, index: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(
        seed, spawn_key=(index, zlib.crc32(name.encode()))))


def grid_cells(distributions: tuple) -> list[dict]:
    """The grid's cells, {name: value} each, in order (``[{}]`` without a grid)."""
    grid = [d for d in distributions if d.kind == 'grid']
    return [dict(zip((d.name for d in grid), values))
            for values in itertools.product(*(d.args for d in grid))]


def _value(dist: Distribution, rng: np.random.Generator):
    a = dist.args
    if dist.kind == 'uniform':
        return float(rng.uniform(a[0], a[1]))
    if dist.kind == 'normal':
        return float(rng.normal(a[0], a[1]))
    if dist.kind == 'lognormal':
        return float(a[0] * np.exp(a[1] * rng.standard_normal()))
    # choice: an index, so that a value keeps its type (an int stays an int)
    return a[int(rng.integers(len(a)))]


def draw(spec: Spec, index: int, nominal: Mapping[str, object]) -> dict:
    """Trial ``index``'s drawn values {ROS name: value} (absolute: a ``relative`` factor is
    multiplied by ``nominal[name]``), in the spec's (name) order."""
    cells = grid_cells(spec.distributions)
    cell = cells[index % len(cells)]
    values = {}
    for dist in spec.distributions:
        if dist.kind == 'grid':
            value = cell[dist.name]
        else:
            value = _value(dist, _stream(spec.seed, index, dist.name))
        if dist.relative:
            value = float(value) * float(nominal[dist.name])
        values[dist.name] = int(value) if dist.integer else float(value)
    return values


def plant(nominal: Mapping[str, object], drawn: Mapping[str, object]) -> AxisParameters:
    """The drawn plant: the nominal values with ``drawn`` in their place, checked.

    :raises ConfigError: the drawn set is not a valid plant (the message names the
        parameter: :meth:`AxisParameters.validate`).
    """
    values = dict(nominal)
    values.update(drawn)
    return AxisParameters.from_parameters(values)


def invalid_reason(nominal: Mapping[str, object], drawn: Mapping[str, object]) -> str | None:
    """Why the drawn set is not a valid plant, or None if it is."""
    try:
        plant(nominal, drawn)
    except ConfigError as exc:
        return str(exc)
    return None
