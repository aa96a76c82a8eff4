"""The data of an identification, one row per sample period (the closed-loop convention).

Sample i is the measured (y, dy, p1, p2) at its period index k_i (time k_i * period from
the bag's first sample); ``voltage[i]`` is the command that answered it, held over
[t_i, t_i + period] through the valve dynamics, so that the state of the next period is
``Simulator.step(voltage[i])`` from the state of this one. A sample no command answered
(``answered`` False) holds the previous command, as the plant does.

When the bag has ``valve/applied`` (driver_node, or plant_node with ``publish_applied``: the
voltage the valve was driven with over the period that ended at a sample), ``voltage[i]`` is
instead the applied voltage recorded with the next sample i+1 (``applied`` True), over any
missed periods between them too (:func:`applied_voltages`): in realtime the device applies
whichever command is newest at its tick, and a command that arrives a period late leaves the
previous one applied, which the answering command does not show. The last sample, and a
sample whose next one carries no applied value, keep the command rule. Bags without the
stream (lockstep plant_node bags, where the command rule is exact) use the command rule
throughout.

Segments are the runs of consecutive periods: a missed period (k_i > k_{i-1} + 1), a sample
without a finite value, a position step its velocities do not explain (a gap the stamps
hide, :func:`unexplained_steps`) or a new bag starts a new one. A free run never crosses a segment
boundary; the valve's own dynamics run on across them (:mod:`.simulation`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..bag_reader import Topics, read_bag
from ..trial import first_by_stamp, match_by_stamp


class IdentificationError(ValueError):
    """The data cannot be identified from; the message says why in one line."""


@dataclass
class IdentificationData:
    """Per-sample arrays (SI units) of one or more bags; see the module docstring."""

    period: float                 # s
    time: np.ndarray              # s from the first sample of the sample's bag (k * period)
    position: np.ndarray          # m, as measured
    velocity: np.ndarray          # m/s
    pressure_1: np.ndarray        # Pa absolute
    pressure_2: np.ndarray        # Pa absolute
    voltage: np.ndarray           # V: the command answering the sample (held if unanswered)
    answered: np.ndarray          # bool: a command of the sample's stamp was recorded
    segment: np.ndarray           # int: runs of consecutive periods, increasing
    bag: np.ndarray               # int: index into ``source``
    applied: np.ndarray           # bool: ``voltage`` is the device's applied voltage
    #                               (recorded with the next sample), not the command
    source: tuple = ()            # names of the bags (or 'arrays')

    def __len__(self) -> int:
        return int(self.time.size)

    @property
    def index(self) -> np.ndarray:
        """Period index k of each sample within its bag."""
        return np.rint(self.time / self.period).astype(np.int64)

    def segments(self) -> list[tuple[int, int]]:
        """(start, stop) sample ranges of the segments, in order."""
        if len(self) == 0:
            return []
        cut = np.flatnonzero(np.diff(self.segment) != 0) + 1
        edges = np.concatenate(([0], cut, [len(self)]))
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]

    def take(self, mask: np.ndarray) -> IdentificationData:
        """The samples where ``mask`` (bool array) holds; segments renumbered, a removed
        sample splitting its segment."""
        mask = np.asarray(mask, dtype=bool)
        columns = {f.name: getattr(self, f.name)[mask] for f in fields(self)
                   if f.name not in ('period', 'source', 'segment')}
        kept = np.flatnonzero(mask)
        new = np.ones(kept.size, dtype=bool)
        if kept.size:
            new[1:] = (np.diff(kept) != 1) | (np.diff(self.segment[kept]) != 0)
        return IdentificationData(period=self.period, segment=np.cumsum(new) - 1,
                                  source=self.source, **columns)

    def duration(self) -> float:
        """Seconds of data: samples times the period."""
        return len(self) * self.period

    def applied_share(self) -> float:
        """Share of the samples whose voltage is the applied one (0 without any; NaN when
        there are no samples)."""
        return float(np.mean(self.applied)) if len(self) else float('nan')


#: m: a position step between two samples that differs from what their measured velocities
#: explain by more than this starts a new segment (:func:`unexplained_steps`).
POSITION_STEP_LIMIT = 0.5e-3


def unexplained_steps(period: float, index: np.ndarray, position: np.ndarray,
                      velocity: np.ndarray) -> np.ndarray:
    """Per sample, whether the step into it from the previous sample is not one its periods
    explain: |y_i - y_{i-1} - (dy_i + dy_{i-1}) / 2 (k_i - k_{i-1}) period| above
    :data:`POSITION_STEP_LIMIT`.

    Stamps are the receiver's clock: a receiver that stalls gets the frames from before a
    device's own stall together with the first one after it, all stamped alike, so the
    period indices put the missed periods before the bunch instead of inside it, and the
    jump shows only in the samples (docs/identification.md)."""
    out = np.zeros(index.size, dtype=bool)
    if index.size > 1:
        expected = 0.5 * (velocity[1:] + velocity[:-1]) * np.diff(index) * period
        with np.errstate(invalid='ignore'):
            out[1:] = np.abs(np.diff(position) - expected) > POSITION_STEP_LIMIT
    return out


def _segments_of(index: np.ndarray, valid: np.ndarray, bag: np.ndarray,
                 unexplained: np.ndarray | None = None) -> np.ndarray:
    """Segment numbers: a new one after a missed period, an invalid sample or a new bag,
    and at a step the velocities do not explain (``unexplained``)."""
    new = np.ones(index.size, dtype=bool)
    new[1:] = (np.diff(index) != 1) | (np.diff(bag) != 0) | ~valid[:-1]
    if unexplained is not None:
        new |= unexplained
    return np.cumsum(new) - 1


def from_arrays(period: float, position, velocity, pressure_1, pressure_2, voltage,
                answered=None, index=None, source: str = 'arrays',
                applied=None) -> IdentificationData:
    """IdentificationData of offline arrays, one bag: sample i at period index ``index[i]``
    (default i), ``voltage[i]`` answering it. Samples with a non-finite value are dropped
    (each starts a new segment); an unanswered one (``answered`` False) holds the previous
    command (0 V before the first).

    :param applied: optional, per sample the voltage (V) the valve was driven with over the
        period that ended at it (``valve/applied``), NaN where not recorded: where sample
        i+1 has a finite value, it replaces ``voltage[i]``
        (:func:`applied_voltages`)."""
    arrays = [np.asarray(a, dtype=float) for a in (position, velocity, pressure_1,
                                                   pressure_2, voltage)]
    n = arrays[0].size
    if not (period > 0.0 and math.isfinite(period)):
        raise IdentificationError(f'the period must be a finite number > 0 s, got {period!r}')
    if any(a.shape != (n,) for a in arrays):
        raise IdentificationError('position, velocity, pressures and voltage must be 1-d '
                                  'arrays of one length')
    answered = (np.ones(n, dtype=bool) if answered is None
                else np.asarray(answered, dtype=bool) & np.isfinite(arrays[4]))
    index = np.arange(n, dtype=np.int64) if index is None else np.asarray(index, np.int64)
    if index.shape != (n,) or (n > 1 and np.any(np.diff(index) <= 0)):
        raise IdentificationError('the period indices must increase')
    voltage = _held(arrays[4], answered)
    valid = np.all(np.isfinite(np.vstack(arrays[:4])), axis=0) if n else np.ones(0, bool)
    bag = np.zeros(n, dtype=np.int64)
    segment = _segments_of(index, valid, bag,
                           unexplained_steps(float(period), index, arrays[0], arrays[1]))
    use = np.zeros(n, dtype=bool)
    if applied is not None:
        applied = np.asarray(applied, dtype=float)
        if applied.shape != (n,):
            raise IdentificationError('the applied voltages must be a 1-d array of the '
                                      'samples\' length')
        voltage, use = applied_voltages(voltage, applied, bag)
    data = IdentificationData(period=float(period), time=index * float(period),
                              position=arrays[0], velocity=arrays[1], pressure_1=arrays[2],
                              pressure_2=arrays[3], voltage=voltage, answered=answered,
                              segment=segment, bag=bag, applied=use, source=(source,))
    return data.take(valid) if not np.all(valid) else data


def applied_voltages(command: np.ndarray, applied: np.ndarray,
                     bag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(voltage per sample, whether it is the applied one): ``voltage[i] = applied[i + 1]``
    where sample i+1 is of sample i's bag and its applied value is finite, else
    ``command[i]``.

    ``voltage[i]`` is held from t_i to the next sample, over any missed periods between
    them too (:func:`.simulation.valve_inputs`): a device that stalls steps its model over
    the periods it missed with the voltage its next frame reports, and one whose frame was
    lost held the command answering sample i, which its next frame reports as well.

    :param command: V per sample, the command rule's voltage (answering, or held).
    :param applied: V per sample, recorded with it for the period that ended there (NaN:
        none).
    :param bag: the bag of each sample."""
    use = np.zeros(command.size, dtype=bool)
    voltage = command.astype(float).copy()
    if command.size > 1:
        use[:-1] = (bag[1:] == bag[:-1]) & np.isfinite(applied[1:])
        voltage[:-1] = np.where(use[:-1], applied[1:], voltage[:-1])
    return voltage, use


def _held(voltage: np.ndarray, answered: np.ndarray) -> np.ndarray:
    """``voltage`` with each unanswered sample holding the last answered command (0 V
    before the first)."""
    last = np.where(answered, np.arange(voltage.size), -1)
    np.maximum.accumulate(last, out=last)
    held = np.where(last >= 0, voltage[np.maximum(last, 0)], 0.0)
    return held.astype(float)


def period_indices(stamps_ns: np.ndarray) -> tuple[float, np.ndarray]:
    """(period s, index per stamp) of sorted unique stamps: k_i = max(k_{i-1} + 1,
    round((stamp_i - stamp_0) / period)), so absolute deadlines do not drift and a jump of
    more than 1 is a missed period.

    The period is the mean of the stamp steps within half a median step of the median
    step (the jitter of consecutive steps cancels in their sum; missed periods are left
    out). The median step itself is biased by jittered stamps (a realtime loop's receive
    times), enough to read a missed period every few hundred samples
    (docs/identification.md)."""
    steps = np.diff(stamps_ns).astype(float)
    if steps.size == 0:
        raise IdentificationError('fewer than two samples')
    median = float(np.median(steps))
    near = steps[(steps > 0.5 * median) & (steps < 1.5 * median)]
    period_ns = float(np.mean(near)) if near.size else median
    nominal = np.rint((stamps_ns - stamps_ns[0]) / period_ns).astype(np.int64)
    # k_i = max(k_{i-1} + 1, n_i)  <=>  k_i - i = running max of (n_i - i)
    offset = np.maximum.accumulate(nominal - np.arange(nominal.size))
    return period_ns * 1e-9, offset + np.arange(nominal.size)


def _one_bag(path, topics: Topics, namespace, use_applied: bool = True) -> dict:
    recording = read_bag(path, topics, namespace, with_applied=use_applied)
    missing = [role for role in ('pressure_1', 'pressure_2') if role not in recording.topics]
    if missing:
        raise IdentificationError(f'{path}: the bag has no {" and no ".join(missing)} '
                                  'topic: the pressures are needed to identify the valve')
    trial = recording.trial
    stamps, (y, dy), _ = first_by_stamp(trial.state.stamp_ns, trial.state.position,
                                        trial.state.velocity)
    if stamps.size < 2:
        raise IdentificationError(f'{path}: fewer than two state samples')
    p1, _ = match_by_stamp(stamps, trial.pressure_1.stamp_ns, trial.pressure_1.pressure)
    p2, _ = match_by_stamp(stamps, trial.pressure_2.stamp_ns, trial.pressure_2.pressure)
    voltage, answered = match_by_stamp(stamps, trial.command.stamp_ns, trial.command.voltage)
    applied = None
    if use_applied and recording.applied.stamp_ns.size:
        applied, _ = match_by_stamp(stamps, recording.applied.stamp_ns,
                                    recording.applied.voltage)
    period, index = period_indices(stamps)
    return dict(period=period, index=index, position=y, velocity=dy, pressure_1=p1,
                pressure_2=p2, voltage=voltage, answered=answered, applied=applied)


def load(paths, topics: Topics = Topics(), namespace=None,
         period_tolerance: float = 1e-3, use_applied: bool = True) -> IdentificationData:
    """IdentificationData of the bags at ``paths`` (pneumatic_eval.bag_reader.read_bag;
    every trial role): state samples by stamp, the pressures and the command of each
    matched by stamp, and ``valve/applied`` when the bag has it and ``use_applied`` (the
    module docstring's rule), each bag its own segments.

    :raises IdentificationError: a bag lacks a pressure topic, has fewer than two samples,
        or the bags' periods differ by more than ``period_tolerance`` (relative).
    :raises pneumatic_eval.bag_reader.BagError: a bag is unreadable.
    """
    parts = []
    for path in paths:
        bag = _one_bag(path, topics, namespace, use_applied)
        if parts and abs(bag['period'] / parts[0].period - 1.0) > period_tolerance:
            raise IdentificationError(f'{path}: sample period {bag["period"]:g} s, the first '
                                      f'bag has {parts[0].period:g} s')
        period = bag.pop('period')
        parts.append(from_arrays(period, source=str(path), **bag))
    if not parts:
        raise IdentificationError('no bag given')
    return concatenate(parts)


def concatenate(parts: list) -> IdentificationData:
    """One IdentificationData of several (each part's bags and segments kept apart)."""
    sources, columns, segment_base = [], {}, 0
    for part in parts:
        for f in fields(part):
            if f.name in ('period', 'source'):
                continue
            value = getattr(part, f.name)
            if f.name == 'segment':
                value = value + segment_base
            elif f.name == 'bag':
                value = value + len(sources)
            columns.setdefault(f.name, []).append(value)
        segment_base += int(part.segment.max()) + 1 if len(part) else 0
        sources.extend(part.source)
    return IdentificationData(period=parts[0].period, source=tuple(sources),
                              **{name: np.concatenate(v) for name, v in columns.items()})


def held_out_mask(data: IdentificationData, holdout: float) -> np.ndarray:
    """Per sample, whether it lies in the last ``holdout`` share (0 <= holdout < 1) of its
    bag's span of periods."""
    if not 0.0 <= holdout < 1.0:
        raise IdentificationError(f'--holdout must be in [0, 1), got {holdout!r}')
    held = np.zeros(len(data), dtype=bool)
    index = data.index
    for number in np.unique(data.bag):
        mine = data.bag == number
        k = index[mine]
        cut = k[0] + int(round((1.0 - holdout) * (k[-1] + 1 - k[0])))
        held[mine] = k >= cut
    return held


def split(data: IdentificationData, holdout: float) -> tuple:
    """(fit part, held-out part): :func:`held_out_mask`'s samples held out."""
    held = held_out_mask(data, holdout)
    return data.take(~held), data.take(held)


def source_names(data: IdentificationData) -> str:
    """The bags' names, for a report line ('a.mcap, b.mcap')."""
    return ', '.join(Path(s).name for s in data.source)
