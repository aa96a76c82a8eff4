"""diagnostic_msgs helpers shared by the nodes."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN,
                          DiagnosticStatus.ERROR, DiagnosticStatus.STALE)
HARDWARE_ID = 'pneumatic_axis'


def status(name: str, level: bytes, message: str,
           values: dict[str, Any]) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` ({key: value}) as key-value strings."""
    msg = DiagnosticStatus(level=level, name=name, message=message, hardware_id=HARDWARE_ID)
    msg.values = [KeyValue(key=str(k), value=_text(v)) for k, v in values.items()]
    return msg


def array(stamp: Time, *statuses: DiagnosticStatus) -> DiagnosticArray:
    """A DiagnosticArray stamped ``stamp`` (builtin_interfaces/Time) holding ``statuses``."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def values_of(status_msg: DiagnosticStatus) -> dict[str, str]:
    """{key: value string} of a DiagnosticStatus."""
    return {kv.key: kv.value for kv in status_msg.values}


def _text(value):
    if isinstance(value, float):
        return repr(value)
    return str(value)
