"""evaluator_node: records every contract topic into an MCAP bag and reports I(e, u).

Subscribes to every stream of contract.STREAMS (``valve/applied`` too) with the recorder's
QoS (reliable, depth contract.SAMPLE_HISTORY_DEPTH). Every ``take_period`` s (wall clock) it
takes the messages waiting (:class:`pneumatic_eval.polled_subscription.PolledSubscription`:
serialized bytes, no executor callback per message), merges them in the order they were
received, and writes each message's bytes unchanged into a bag directory
(:class:`pneumatic_eval.mcap_recorder.BagRecorder`): log time = when the middleware received
it, on the system clock, or with ``use_sim_time:=true`` the simulated time of the last
``/clock`` received before it; publish time = the header stamp in the bytes. A topic's
channel is created at its first message, with the QoS its publishers offer. Before any
message the bag gets the recording parameters (:meth:`EvaluatorNode.recording_parameters`:
the valve and steady_state_after, read-only here), which ``analyze`` evaluates it with.

The sample messages' bytes are kept; every ``metrics_period`` s (wall clock) they are
decoded a block at a time (:mod:`pneumatic_common.cdr_batch`) into a
:class:`pneumatic_eval.trial.TrialBuilder`, and the trial so far is
evaluated with the same function ``analyze`` uses offline and published on
``/diagnostics``. An evaluation that takes long (a long trial) spaces the next ones so that
they use at most ``metrics_cpu_share`` of a core (2 %: the 1 kHz loop shares the cores).

State is subscribed last (:func:`pneumatic_eval.trial_end.state_waits_for`); the trial ends
by the rule of :mod:`pneumatic_eval.trial_end`, or on SIGINT/SIGTERM: the node then writes
``report.json`` (the final metrics, computed from exactly what the bag holds) into the bag
directory, closes the bag (summary, metadata.yaml) and exits 0 (1: a lockstep stream late).

A trial in which a contract topic is missing (:func:`pneumatic_eval.trial.completeness`:
fewer than 10 % of the state samples matched) gets no index: ``I_eu`` null and the roles
in ``missing_topics`` of report.json, the reason in ``warnings``, and an ERROR status on
/diagnostics while it lasts.
"""
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from pneumatic_common import cdr, contract, diagnostics, stop_signals
from pneumatic_common.node_logging import log
from pneumatic_common.node_parameters import ParameterBinding
from pneumatic_common.node_runtime import run
from pneumatic_common.params import ConfigError
from pneumatic_common.realtime import apply_realtime_settings, realtime_settings

from . import bag_metadata, evaluator_report, trial
from .evaluator_report import REPORT_NAME
from .evaluator_settings import SCHEMA, EvaluatorSettings, default_output
from .mcap_recorder import BagRecorder, QosProfile, RecorderError
from .polled_subscription import PolledSubscription
from .receive_order import ReceiveOrder, lost_messages
from .sample_blocks import add_block
from .trial_end import TrialEnd, state_waits_for

#: role -> (topic, message class, the contract's offered QoS when no publisher is known),
#: every stream of the contract (contract.STREAMS).
STREAMS = {stream.role: (stream.topic, stream.message_class(), stream.publisher_qos)
           for stream in contract.STREAMS}
#: s of log time after which the open chunk is written even below chunk_size: a SIGKILL
#: loses at most this much (docs/evaluation.md).
CHUNK_DURATION = 0.5


class EvaluatorNode(Node):
    """Records the contract topics and evaluates the trial; see the module docstring."""

    node_name = 'evaluator_node'

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self._binding = ParameterBinding(
            self, EvaluatorSettings.from_parameters, on_change=self._on_settings,
            read_only=bag_metadata.RECORDED, schema=SCHEMA)
        self.settings = self._binding.value
        # A recorder that the loop's real-time processes starve falls behind and loses
        # messages: it runs at a priority of its own (docs/performance.md).
        apply_realtime_settings(self, *realtime_settings(self._binding.values))
        output = Path(self.settings.output) if self.settings.output else default_output()
        try:
            self.recorder = BagRecorder(
                output, self.settings.compression, self.settings.chunk_size,
                custom_data={'recorded_by': self.get_fully_qualified_name()},
                parameters=self.recording_parameters(),
                chunk_duration_ns=round(CHUNK_DURATION * 1e9))
        except RecorderError as exc:
            raise ConfigError(f'parameter "output" = {str(output)!r}: {exc}') from None
        self.builder = trial.TrialBuilder()
        self.undecodable = 0
        self.end_reason = 'stopped'
        self._channels = {}
        self._end = TrialEnd()
        self._last_stamp = {role: None for role in STREAMS}
        self._pending = {role: [] for role in contract.TRIAL_ROLES}
        self._layouts = {}
        self._finished = False
        self._closed = False
        self._next_evaluation = 0.0
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, 10)
        self._sim_time = self.get_clock().ros_time_is_active
        self._recorded = {}
        # Every role's topic name as resolved (remappings, namespace), before its
        # subscription exists: in lockstep state is subscribed last, perhaps never.
        self._topics = {role: self.resolve_topic_name(topic)
                        for role, (topic, _, _) in STREAMS.items()}
        for role in STREAMS:
            if role != 'state':
                self._subscribe(role)
        # State is subscribed last (:meth:`_subscribe_state_when_ready`).
        self._gate_since = time.monotonic()
        self.create_timer(self.settings.take_period, self._take, clock=self._wall)
        self.create_timer(self.settings.metrics_period, self._on_metrics_timer, clock=self._wall)
        self._sim_now_ns = None         # the last /clock taken (simulated time)
        self._order = ReceiveOrder()    # taken messages not yet written, the longest lag
        self.create_timer(0.05, self._on_housekeeping, clock=self._wall)
        self.get_logger().info(f'recording into {self.recorder.directory}'
                               + (f' for {self.settings.duration:g} s of sample time'
                                  if self.settings.duration else ' until stopped'))

    def _on_settings(self, settings):
        self.settings = settings

    def recording_parameters(self) -> dict:
        """What the figures are computed with, for the bag's metadata (bag_metadata.RECORDED):
        analyze evaluates the bag with these rather than with its own config/."""
        valve = self.settings.axis.valve
        return {'valve.conductance_max': repr(valve.conductance_max),
                'valve.voltage_max': repr(valve.voltage_max),
                'steady_state_after': repr(float(self.settings.steady_state_after))}

    # -- recording -------------------------------------------------------------------
    def _subscribe(self, role):
        topic, msg_type, _ = STREAMS[role]
        sub = PolledSubscription(self, msg_type, topic, contract.recorder_subscriber_qos())
        self._recorded[role], self._topics[role] = sub, sub.topic_name

    def _waiting_for(self) -> list:
        """The topics the state subscription still waits for (:func:`trial_end.state_waits_for`)."""
        roles = state_waits_for(self._sim_time,
                                lambda role: self._recorded[role].publisher_count() > 0,
                                lambda role: self._last_stamp[role] is not None)
        return [self._topics[role] for role in roles]

    def _subscribe_state_when_ready(self):
        """Subscribe to ``state`` last, once :meth:`_waiting_for` is empty or after
        ``end_timeout`` (lockstep) or ``start_timeout`` (realtime) s, warning which stream
        has not come: the trial starts with the first state recorded."""
        waiting = self._waiting_for()
        timeout, what = ((self.settings.end_timeout, 'no publisher of') if self._sim_time
                         else (self.settings.start_timeout, 'no message on'))
        if waiting and time.monotonic() - self._gate_since < timeout:
            return
        if waiting:
            self.get_logger().warn(f'{what} {", ".join(waiting)} after {timeout:g} s: '
                                   'subscribing to state anyway')
        self._subscribe('state')

    def _channel(self, role):
        if role not in self._channels:
            topic = self._topics[role]
            try:
                offered = [QosProfile.from_rclpy(info.qos_profile)
                           for info in self.get_publishers_info_by_topic(topic)]
            except Exception:  # noqa: BLE001 - rcl fails once Ctrl-C shut the context down
                offered = []
            self._channels[role] = self.recorder.add_topic(
                topic, contract.TOPIC_TYPES[STREAMS[role][0]],
                offered or [QosProfile.from_rclpy(STREAMS[role][2]())])
        return self._channels[role]

    def _take(self, final=False):
        """Record the messages waiting, in the order they were received: all of them if
        ``final``, else those received receive_order.RECEIVE_ORDER_WINDOW_NS before now or
        earlier (:meth:`pneumatic_eval.receive_order.ReceiveOrder.take`)."""
        if self._finished:
            return
        self._order.take(self._recorded, self._on_message, final)

    def _log_time_ns(self, role, stamp, received_ns):
        """Receive time on the ROS clock: the middleware's receive time, or under
        use_sim_time the last /clock received before the message (this one, for /clock).

        Whether simulated time is active is read every 50 ms (:meth:`_on_housekeeping`), not per
        message: rclpy's property costs a few microseconds, 4000 times a second."""
        if role == 'clock' and stamp is not None:
            self._sim_now_ns = stamp
        if not self._sim_time:
            return received_ns
        # Before the first /clock, 0, as a ROS clock before its first /clock (not the node's
        # clock: rclpy's time source may have had a /clock this subscription has not).
        return 0 if self._sim_now_ns is None else self._sim_now_ns

    def _on_message(self, role, data, received_ns):
        """Record the bytes; keep a sample's bytes for the next decoding in a block."""
        if self._finished:
            return
        try:
            stamp = cdr.decode_clock(data) if role == 'clock' else cdr.header_stamp_ns(data)
        except cdr.CdrError:
            stamp = None
        log_ns = self._log_time_ns(role, stamp, received_ns)
        try:
            self.recorder.write(self._channel(role), data, log_ns,
                                None if role == 'clock' else stamp)
        except (OSError, RecorderError) as exc:
            self.get_logger().error(f'cannot write to the bag: {exc}; stopping')
            self.exit_code = 1
            self._finish('write error')
            return
        if stamp is None:
            self.undecodable += 1
            return
        pending = self._pending.get(role)
        if pending is None:                   # /clock, /diagnostics: recorded only
            return
        pending.append((data, log_ns))
        self._last_stamp[role] = stamp
        if role == 'state':
            self._on_state_stamp(stamp)
        elif self._end.ending:
            self._check_end()

    def _decode_pending(self):
        """Decode the samples received since the last call into the trial, per topic with
        the vectorized decoders (a message that does not decode is counted and skipped)."""
        for role, pending in self._pending.items():
            if pending:
                self._pending[role] = []
                datas, logs = zip(*pending)
                self.undecodable += add_block(self.builder, role, datas, logs, self._layouts)

    def lost_messages(self) -> dict:
        """{topic: messages published and never received} for the recorded streams that
        lost any (publication sequence gaps; /diagnostics, with several writers, left out)."""
        return lost_messages(self._recorded, self._topics)

    def loss_warnings(self, timing: bool = False) -> list:
        """One line per recorded stream that lost messages, one if the recorder fell behind
        by more than evaluator_report.LAG_WARN_S, and with ``timing`` (the report) one if
        the realtime loop answered late (trial.late_commands)."""
        late = ''
        if timing and not self._sim_time:
            late = trial.late_commands(self.builder.trial(), self._topics['command'])[2]
        return evaluator_report.loss_warnings(self.lost_messages(), self._order.max_lag_ns, late)

    # -- end of the trial (pneumatic_eval.trial_end) ------------------------------------
    def _on_state_stamp(self, stamp):
        if self._end.on_state(stamp, self._last_stamp, self.settings.duration, self._sim_time,
                              time.monotonic()):
            self._check_end()

    def _on_housekeeping(self):
        if 'state' not in self._recorded:
            self._subscribe_state_when_ready()
        self._sim_time = self.get_clock().ros_time_is_active
        self._check_end()

    def _check_end(self):
        if self._finished:
            return
        verdict = self._end.verdict(self._last_stamp, self.settings.end_timeout,
                                    self._sim_time, time.monotonic())
        if verdict is None:
            return
        if verdict.incomplete:
            self.get_logger().error(f'{verdict.late} (lockstep): the trial is incomplete')
            self.exit_code = 1
        elif verdict.late:
            self.get_logger().warn(verdict.late)
        self._finish(verdict.reason)

    def _finish(self, reason):
        """Stop recording and leave spin; shutdown() writes the report and closes."""
        if self._finished:
            return
        self._finished = True
        self.end_reason = reason
        self.get_logger().info(f'{reason}: closing the bag')
        request = stop_signals.stop_request()
        if request is not None:
            request.request()           # run() ends the spin and calls shutdown()
        else:
            self.context.try_shutdown()

    # -- metrics ---------------------------------------------------------------------
    def evaluate(self):
        self._decode_pending()
        return trial.evaluate(self.builder.trial(), self.settings.axis.valve,
                              self.settings.steady_state_after, buffer=self.builder.buffer)

    def _on_metrics_timer(self):
        now = time.monotonic()
        if self._finished:
            return
        self._decode_pending()
        if 'state' not in self._recorded:
            self._publish_waiting()
            return
        if now < self._next_evaluation or not self.builder.count('state'):
            return
        started = time.perf_counter()
        # At the recorder's priority: a lower one could starve it mid-evaluation on an
        # overloaded machine, and with it the takes (same thread); metrics_cpu_share bounds it.
        evaluation = self.evaluate()
        spent = time.perf_counter() - started
        self._next_evaluation = now + spent / self.settings.metrics_cpu_share
        self._publish_metrics(evaluation.metrics, self.completeness(evaluation))

    def _publish_metrics(self, m, complete=None, final=False):
        """/diagnostics status of the trial so far: every metric (:meth:`metric_values`);
        ERROR, with the reason, while a contract topic is missing (trial.completeness), and
        I(e,u) then not given."""
        if not self.context.ok():
            return
        level, message, values = evaluator_report.status(
            m, complete, recorder=self.recorder, topics=self._topics,
            lost=self.lost_messages(), max_lag_ns=self._order.max_lag_ns,
            undecodable=self.undecodable, warnings=self.loss_warnings(), final=final)
        self._publish_status(level, message, values)

    def _publish_waiting(self):
        """/diagnostics while state is not yet subscribed (evaluator_report.waiting_status)."""
        self._publish_status(*evaluator_report.waiting_status(self._waiting_for(),
                                                              self.recorder))

    def _publish_status(self, level, message, values):
        try:
            self.diag_pub.publish(diagnostics.array(
                self.get_clock().now().to_msg(),
                diagnostics.status(f'{self.get_name()}: metrics', level, message, values)))
        except Exception:  # noqa: BLE001 - the context can shut down (Ctrl-C) at any moment
            pass

    def metric_values(self, m, missing=()) -> dict:
        """{name: value} of every metric (metrics.METRICS) for /diagnostics: a figure that
        is not available reads ``n/a: <reason>``; I_eu is n/a while a topic is missing."""
        return evaluator_report.metric_values(m, missing, self._topics)

    def completeness(self, evaluation):
        """The contract topics the trial lacks (:func:`pneumatic_eval.trial.completeness`)."""
        return trial.completeness(self.builder.trial(), evaluation, self._topics)

    def report(self, evaluation):
        """The final report: metrics, counts and settings (written as report.json).

        A trial missing a contract topic gets ``I_eu`` null: no index over it."""
        return evaluator_report.report(
            evaluation, self.completeness(evaluation), recorder=self.recorder,
            end_reason=self.end_reason, warnings=self.loss_warnings(timing=True),
            lost=self.lost_messages(), max_lag_ns=self._order.max_lag_ns,
            undecodable=self.undecodable, rejected_references=self.builder.rejected_references,
            axis=self.settings.axis, topics=self._topics)

    def shutdown(self):
        """Take what is still waiting, write report.json and close the bag (called once
        spin has ended). A second Ctrl-C meanwhile is ignored: the bag closes whole."""
        if self._closed:
            return
        self._closed = True
        level, summary = 'info', None
        try:
            try:
                self._take(final=True)
            except Exception as exc:  # noqa: BLE001 - anything: the bag must still close
                self._say('error', f'the last take failed ({exc!r}): {len(self._order.held)} '
                                   'messages received at the end are not in the bag')
            self._finished = True
            for sub in self._recorded.values():
                sub.destroy()
            evaluation = self.evaluate()
            complete = self.completeness(evaluation)
            self._publish_metrics(evaluation.metrics, complete, final=True)
            evaluator_report.write_report(self.recorder.directory, self.report(evaluation))
            summary = evaluator_report.summary(self.recorder, evaluation.metrics, complete)
            for warning in complete.warnings:
                self._say('error' if complete.missing else 'warn', warning)
            for warning in self.loss_warnings(timing=True):
                self._say('error' if self.lost_messages() else 'warn', warning)
        except OSError as exc:
            self.exit_code = 1
            level, summary = 'error', f'cannot write {REPORT_NAME}: {exc.strerror}'
        finally:
            self.recorder.close()          # the bag is closed whatever happened above
        self._say(level, summary)

    def _say(self, level, text):
        if self.context.ok():
            log(self.get_logger(), level, text)
        else:       # after Ctrl-C the ROS logger can no longer publish
            print(f'[{level.upper()}] [{self.get_name()}]: {text}', flush=True)


def main(args=None):
    return run(EvaluatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
