"""The recording parameters a bag carries: what its figures were computed with.

The evaluator writes them into every bag it records (:class:`pneumatic_eval.mcap_recorder.
BagRecorder`'s ``parameters``) twice: as the MCAP Metadata record :data:`RECORD_NAME`, right
after the file's header (so a bag cut by kill -9 keeps it, and ``repair_bag`` carries it
over), and in metadata.yaml's ``custom_data``. Keys are the ROS parameter names, values
``repr`` of the number: ``valve.conductance_max`` (C_max, m^3/(s Pa)), ``valve.voltage_max``
(V) and ``steady_state_after`` (s).

:func:`recorded_parameters` reads them back for ``analyze``, which evaluates a bag with its
own valve instead of the current config/ (docs/evaluation.md, "Recording parameters").
ROS-free.
"""
import math
import struct
from pathlib import Path

import yaml

#: Name of the MCAP Metadata record holding the recording parameters.
RECORD_NAME = 'pneumatic_axis.parameters'
#: The parameters a bag records, ROS parameter name -> unit.
RECORDED = {'valve.conductance_max': 'm^3/(s Pa)', 'valve.voltage_max': 'V',
            'steady_state_after': 's'}

MAGIC = b'\x89MCAP0\r\n'
OP_METADATA, OP_DATA_END, OP_FOOTER = 0x0C, 0x0F, 0x02
_RECORD = struct.Struct('<BQ')
_U32 = struct.Struct('<I')


class MetadataError(ValueError):
    """A recorded parameter is not a positive finite number (or steady_state_after < 0)."""


def _string(buf, pos):
    n = _U32.unpack_from(buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]).decode('utf-8', errors='replace'), pos + 4 + n


def _string_map(buf, pos, end):
    size = _U32.unpack_from(buf, pos)[0]
    stop, pos, out = min(pos + 4 + size, end), pos + 4, {}
    while pos < stop:
        key, pos = _string(buf, pos)
        out[key], pos = _string(buf, pos)
    return out


def metadata_records(path: Path) -> dict:
    """{name: {key: value}} of the Metadata records of one .mcap file (the last of a name
    wins), found by stepping over the top-level records from the start; a file cut short
    or damaged yields the records before the damage."""
    found = {}
    try:
        with open(path, 'rb') as file:
            if file.read(len(MAGIC)) != MAGIC:
                return found
            while True:
                head = file.read(_RECORD.size)
                if len(head) < _RECORD.size:
                    break
                opcode, length = _RECORD.unpack(head)
                if opcode in (OP_DATA_END, OP_FOOTER) or opcode == 0:
                    break
                if opcode != OP_METADATA:
                    file.seek(length, 1)
                    continue
                body = file.read(length)
                if len(body) < length:
                    break
                name, pos = _string(body, 0)
                found[name] = _string_map(body, pos, length)
    except (OSError, struct.error, IndexError):
        pass
    return found


def _custom_data(directory: Path) -> dict:
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text())
        return dict(info['rosbag2_bagfile_information'].get('custom_data') or {})
    except (OSError, yaml.YAMLError, TypeError, KeyError, AttributeError):
        return {}


def _number(key, text, source):
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise MetadataError(f'{source}: recorded {key} = {text!r} is not a number') from None
    bad = value < 0.0 if key == 'steady_state_after' else value <= 0.0
    if not math.isfinite(value) or bad:
        raise MetadataError(f'{source}: recorded {key} = {text!r} is out of range')
    return value


def recorded_parameters(bag, files=None) -> dict:
    """{parameter name: value} of :data:`RECORDED` that the bag at ``bag`` (directory or
    .mcap file) carries: from the Metadata record :data:`RECORD_NAME` of its files, else
    from metadata.yaml's ``custom_data``; {} for a bag recorded without them.

    :param files: the bag's .mcap files (default: ``bag`` itself if a file, else its *.mcap).
    :raises MetadataError: a recorded value that is not a valid number.
    """
    bag = Path(bag)
    if files is None:
        files = [bag] if bag.is_file() else sorted(bag.glob('*.mcap'))
    values = {}
    for file in files:
        record = metadata_records(file).get(RECORD_NAME, {})
        values.update({k: v for k, v in record.items() if k in RECORDED and k not in values})
    if bag.is_dir():
        custom = _custom_data(bag)
        values.update({k: v for k, v in custom.items() if k in RECORDED and k not in values})
    return {key: _number(key, values[key], bag) for key in RECORDED if key in values}
