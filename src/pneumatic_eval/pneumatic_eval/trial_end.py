"""When a recorded trial ends, ROS-free: the evaluator's end-of-trial rule.

The trial ends when ``duration`` s of sample time have been recorded (in realtime counted
from the first sample at which the commands and the reference have arrived too:
:meth:`TrialEnd.start`) and the pressures and commands have caught up (in realtime at most
``end_timeout`` s of wall time later; in lockstep a stream not there by then makes the trial
incomplete). :class:`pneumatic_eval.evaluator_node.EvaluatorNode` feeds it the state stamps
and the last stamp of each stream, and finishes the recording on its verdict.
"""
from typing import Callable, NamedTuple, Optional

from pneumatic_common.contract import STREAMS

#: The streams besides the state that I(e, u) needs; in realtime the trial's duration counts
#: from the first sample at which each has arrived (the pressures come with the state).
INDEX_ROLES = ('command', 'reference')
#: The streams that must reach the end stamp before the trial ends.
CATCH_UP_ROLES = ('pressure_1', 'pressure_2', 'command')
#: Lockstep: the streams whose publishers the recorder must have matched before it
#: subscribes to state (and so lets the plant start).
LOCKSTEP_FIRST_ROLES = ('pressure_1', 'pressure_2', 'command', 'reference', 'clock')
#: Realtime: the streams from which the recorder must have received a message before it
#: subscribes to state (the contract's other trial streams).
REALTIME_FIRST_ROLES = tuple(s.role for s in STREAMS if s.trial and s.role != 'state')


def state_waits_for(lockstep: bool, has_publisher: Callable[[str], bool],
                    has_message: Callable[[str], bool]) -> list:
    """The roles the recorder's state subscription, made last, still waits for.

    Lockstep: those of LOCKSTEP_FIRST_ROLES without a matched publisher. The lockstep plant
    starts when ``lockstep_subscribers`` readers of state have matched, and the reference
    and the first commands are not sent again once time moves on: subscribed last, the
    recorder lets the trial start only when it can receive them, so that what it records
    does not depend on how fast discovery ran.

    Realtime: those of REALTIME_FIRST_ROLES without a message yet. A publisher's first
    message can reach a new recorder seconds after another's, and after a recorder was
    killed several seconds after the match, whatever the trial's duration
    (docs/evaluation.md): the trial then starts with every stream flowing."""
    if lockstep:
        return [role for role in LOCKSTEP_FIRST_ROLES if not has_publisher(role)]
    return [role for role in REALTIME_FIRST_ROLES if not has_message(role)]


class Verdict(NamedTuple):
    """How the trial ends: ``reason`` (the report's end_reason), ``late`` (which streams did
    not catch up within end_timeout, or ''), ``incomplete`` (lockstep: a stream is missing
    at the end, an error)."""

    reason: str
    late: str = ''
    incomplete: bool = False


class TrialEnd:
    """The end-of-trial state: the first sample stamp, the end stamp, since when it ends.

    Stamps are ns of sample time; ``now`` arguments are s of a monotonic wall clock.
    """

    def __init__(self):
        self.first_stamp: Optional[int] = None
        self.end_stamp: Optional[int] = None
        self.ending_since: Optional[float] = None

    @property
    def ending(self) -> bool:
        """True once the end stamp has been reached (the other streams may still catch up)."""
        return self.ending_since is not None

    def on_state(self, stamp: int, last_stamp: dict, duration: float, lockstep: bool,
                 now: float) -> bool:
        """Take a state sample's stamp; True when it reaches the end stamp for the first time
        (call :meth:`verdict` then).

        :param last_stamp: {role: the last stamp received, or None}.
        :param duration: s of sample time to record (0: until stopped).
        """
        if self.first_stamp is None:
            self.first_stamp = stamp
        if self.end_stamp is None and duration > 0.0:
            start = self.start(stamp, last_stamp, duration, lockstep)
            if start is not None:
                self.end_stamp = start + round(duration * 1e9)
        if self.end_stamp is not None and stamp >= self.end_stamp and self.ending_since is None:
            self.ending_since = now
            return True
        return False

    def start(self, stamp: int, last_stamp: dict, duration: float,
              lockstep: bool) -> Optional[int]:
        """The sample stamp from which ``duration`` counts (ns), or None while it waits.

        Lockstep (use_sim_time): the first sample, so that the trial does not depend on the
        order in which streams arrive. Realtime: the first sample at which the streams the
        index needs besides the state (INDEX_ROLES) have been received (a recorder started
        beside a running loop can be matched by one publisher seconds after another:
        docs/evaluation.md), or, when one still
        has not come ``duration`` s after the first sample, that instant: the trial then
        ends without it and says so (:func:`pneumatic_eval.trial.completeness`)."""
        if lockstep:
            return self.first_stamp
        if all(last_stamp[role] is not None for role in INDEX_ROLES):
            return stamp
        limit = self.first_stamp + round(duration * 1e9)
        return limit if stamp >= limit else None

    def verdict(self, last_stamp: dict, end_timeout: float, lockstep: bool,
                now: float) -> Optional[Verdict]:
        """How the trial ends now, or None while it has not reached its end or waits for
        the streams of CATCH_UP_ROLES (at most ``end_timeout`` s)."""
        if self.ending_since is None:
            return None
        # Lockstep: a stream with no message yet is waited for too (its messages may only
        # be behind, never legitimately absent).
        waiting = [role for role in CATCH_UP_ROLES
                   if (last_stamp[role] is None and lockstep)
                   or (last_stamp[role] is not None and last_stamp[role] < self.end_stamp)]
        if not waiting:
            return Verdict('duration reached')
        if now - self.ending_since > end_timeout:
            late = (f'{", ".join(waiting)} did not reach the end of the trial '
                    f'within {end_timeout:g} s')
            if lockstep:
                # Lockstep: a wall-clock limit may stop the trial, never shorten it.
                return Verdict('incomplete: end_timeout', late, incomplete=True)
            return Verdict('duration reached', late)
        return None
