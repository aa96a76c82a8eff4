"""driver_node: the rig on the topic contract, in place of plant_node (docs/hardware.md).

A managed (lifecycle) node, as ros2_control's hardware components are. It starts
*unconfigured*: no socket, nothing sent to the board. ``configure`` binds the UDP socket and
waits up to ``configure_timeout`` for a valid sensor frame (the board answers), else fails
and stays unconfigured; *inactive*, it publishes the samples and answers every frame with
0 V and ENABLE clear; only ``activate`` lets valve commands through; ``deactivate``,
``cleanup``, ``shutdown``, an error in a transition and a stop of the process put the valve
at 0 V with ENABLE clear. ``autostart`` (for the simulated path) configures and activates
at start. The transitions are rclpy's standard services (``<node>/change_state``,
``<node>/get_state``): ``ros2 run pneumatic_plant lifecycle driver_node activate`` or
``ros2 lifecycle set``.

Wires a :class:`pneumatic_plant.driver.DriverCore` to ROS: a receiver thread takes each
sensor frame from the UDP link (:class:`pneumatic_plant.transport.UdpTransport`), stamps it
with the ROS clock at receipt and publishes the accepted sample (``state`` + both chamber
pressures, one stamp; then ``valve/applied``, the voltage the frame says the device drove
the valve with over the period that ended with it); each ``valve/command`` goes to the
device as a command frame that echoes the sensor sequence of the sample it answers.
Services ``estop`` and ``reset_estop`` (std_srvs/Trigger) latch and clear the safe state;
``/diagnostics`` carries the counters, the lifecycle state and the link's status. The
device's own clock (``device_time_s``) is kept for diagnostics only; the core's timeouts
run on the monotonic clock.
"""
import sys
import threading
import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pneumatic_common import cdr, contract, diagnostics
from pneumatic_common.node_logging import log
from pneumatic_common.node_parameters import ParameterBinding
from pneumatic_common.node_runtime import run, running
from pneumatic_common.params import ConfigError
from pneumatic_common.realtime import (apply_realtime_settings, prefer_asynchronous_publication,
                                       realtime_settings)

from .driver import DriverCore
from .driver_settings import SCHEMA, DriverSettings
from .sample_publisher import SamplePublisher
from .transport import UdpTransport, check_port, resolve_ipv4

GIL_SWITCH_INTERVAL = 1e-4   # s (sys.setswitchinterval): see DriverNode.__init__


_LEVELS = {'ok': diagnostics.OK, 'warn': diagnostics.WARN, 'error': diagnostics.ERROR}

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class DriverNode(LifecycleNode):
    """The hardware driver; see the module docstring."""

    node_name = 'driver_node'

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self._binding = ParameterBinding(
            self, DriverSettings.from_parameters, on_change=self._on_settings, schema=SCHEMA)
        settings = self._binding.value
        # Addresses that cannot work stop the node at once, whatever the lifecycle.
        resolve_ipv4(settings.local_address, 'local_address')
        check_port(settings.local_port, 'local_port', allow_zero=True)
        resolve_ipv4(settings.device_address, 'device_address')
        check_port(settings.device_port, 'device_port')
        self._lock = threading.Lock()
        self.transport = None          # UdpTransport while configured
        self._link = None              # the last transport (its counters, for diagnostics)
        self.core = DriverCore(settings, self._send)
        self._first_frame = threading.Event()
        self._stop = threading.Event()
        self._receiver = None
        self._failure = ''             # why the last transition failed

        self.samples = SamplePublisher(self, applied=True)   # + valve/applied
        self.diag_pub = self.create_publisher(
            diagnostics.DiagnosticArray, contract.DIAGNOSTICS_TOPIC, 10)
        # As plant_node's: best effort, raw bytes decoded by cdr.
        self.create_subscription(JointState, contract.COMMAND_TOPIC, self._on_command,
                                 contract.control_subscriber_qos(reliable=False, depth=100),
                                 raw=True)
        self.malformed_commands = 0     # command bytes that do not decode (dropped)
        self.create_service(Trigger, contract.ESTOP_SERVICE, self._on_estop)
        self.create_service(Trigger, contract.RESET_ESTOP_SERVICE, self._on_reset_estop)
        self._guard_change_state()

        from rclpy.clock import Clock, ClockType
        self.create_timer(settings.diagnostics_period, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        values = self._binding.values
        apply_realtime_settings(self, *realtime_settings(values))   # before the thread
        # Two Python threads (the receiver and the executor's): a thread that waits for the
        # GIL gets it when the holder blocks, or after the switch interval, 5 ms by default,
        # which is five sensor frames; the interval must stay well below a frame period
        # (docs/hardware.md).
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        if settings.autostart:
            self._autostart()
        else:
            self.get_logger().info(
                'unconfigured: nothing is sent to the device until configure, the valve is '
                'enabled only by activate (ros2 run pneumatic_plant lifecycle '
                f'{self.get_name()} configure, then activate)')

    def _autostart(self):
        """configure + activate now; a failure stops the node (ConfigError: exit 2)."""
        for name, trigger in (('configure', self.trigger_configure),
                              ('activate', self.trigger_activate)):
            if trigger() != SUCCESS:
                self._close_link()
                if not running(self.context):
                    return               # stopped meanwhile: run() ends it cleanly
                raise ConfigError(f'autostart: {self._failure or name + " failed"}')

    def _guard_change_state(self):
        """A transition id that is not available in the current state is refused
        (success false) instead of raising out of rclpy's service callback (which stops
        the node)."""
        service = self._service_change_state
        handler = service.callback

        def change_state(request, response):
            try:
                return handler(request, response)
            except _rclpy.RCLError:
                response.success = False
                return response

        service.callback = change_state

    def _on_settings(self, settings):
        with self._lock:
            self.core.apply_settings(settings)

    def _send(self, data):
        """The core's link to the device (called under ``_lock``); nothing while unconfigured."""
        if self.transport is not None:
            self.transport.send(data)

    # -- lifecycle -------------------------------------------------------------------
    def on_configure(self, state):
        """Bind the socket and wait for a valid sensor frame; FAILURE leaves the node
        unconfigured with nothing open."""
        s = self._binding.value
        try:
            transport = UdpTransport((s.local_address, s.local_port),
                                     (s.device_address, s.device_port))
        except ConfigError as exc:
            return self._fail_transition(f'configure failed: {exc}')
        with self._lock:
            self.transport = self._link = transport
            self.core.link_opened()
        self._first_frame.clear()
        self._stop.clear()
        self._receiver = threading.Thread(target=self._receive_loop, args=(transport,),
                                          name='driver_receiver', daemon=True)
        self._receiver.start()
        device = f'{s.device_address}:{s.device_port}'
        if not self._wait_first_frame(s.configure_timeout):
            c = self.core.counters
            self._close_link()
            if not running(self.context):
                return FAILURE           # the process is stopping
            return self._fail_transition(
                f'configure failed: no valid sensor frame from {device} within '
                f'{s.configure_timeout:g} s (datagrams received {c.frames_received}, from '
                f'other addresses {transport.foreign_datagrams}); check that the board runs '
                'and device_address, device_port, local_port')
        local = '%s:%d' % transport.local_address
        self.get_logger().info(
            f'configured: device {device} answers, listening on {local}; publishing '
            f'{contract.STATE_TOPIC}, {", ".join(contract.PRESSURE_TOPICS)}, '
            f'{contract.APPLIED_TOPIC}; the valve '
            'stays at 0 V, disabled, until activate')
        return SUCCESS

    def _wait_first_frame(self, timeout):
        """True once the receiver accepted a frame; False after ``timeout`` s, or at once
        when the process is being stopped (SIGINT, SIGTERM)."""
        deadline = time.monotonic() + timeout
        while not self._first_frame.wait(min(0.05, max(0.0, deadline - time.monotonic()))):
            if time.monotonic() >= deadline or not running(self.context):
                return False
        return True

    def on_activate(self, state):
        ok, message = self._core_call(self.core.activate)
        return SUCCESS if ok else self._fail_transition(message)

    def on_deactivate(self, state):
        self._core_call(self.core.deactivate)
        return SUCCESS

    def on_cleanup(self, state):
        self._close_link()
        self.get_logger().info('unconfigured: socket closed')
        return SUCCESS

    def on_shutdown(self, state):
        self._close_link()
        self.get_logger().info('finalized: socket closed, the valve was left at 0 V, disabled')
        return SUCCESS

    def on_error(self, state):
        """A transition raised: leave the device safe and return to unconfigured."""
        self._close_link()
        self.get_logger().error(f'error in a transition from {state.label}: socket closed, '
                                'the valve left at 0 V, disabled; unconfigured')
        return SUCCESS

    def _fail_transition(self, message):
        self._failure = message
        self.get_logger().error(message)
        return FAILURE

    def _core_call(self, action):
        with self._lock:
            ok, message = action(time.monotonic_ns())
            events = self.core.take_events()
        self._log(events)
        return ok, message

    def _close_link(self):
        """Stop the receiver, send 0 V with ENABLE clear, close the socket (idempotent)."""
        self._stop.set()
        if self._receiver is not None:
            self._receiver.join(timeout=1.0)
            self._receiver = None
        with self._lock:
            if self.transport is not None:
                self.core.deactivate(time.monotonic_ns())
                self.core.take_events()
                self.transport.close()
                self.transport = None

    # -- device -> topics ------------------------------------------------------------
    def _receive_loop(self, transport):
        poll = min(0.005, self.core.settings.stale_timeout / 4.0)
        while not self._stop.is_set():
            try:
                data = transport.receive(poll)
            except OSError:      # the socket was closed
                break
            try:
                now_ns = time.monotonic_ns()
                stamp_ns = self.get_clock().now().nanoseconds
                with self._lock:
                    sample = (self.core.on_datagram(data, now_ns, stamp_ns)
                              if data is not None else None)
                    self.core.poll(now_ns)
                    events = self.core.take_events()
                if sample is not None:
                    self._first_frame.set()
                    self._publish(sample)
                self._log(events)
            except Exception as exc:  # noqa: BLE001 - Ctrl-C shuts the context down first
                if not self.context.ok():
                    break
                # Anything else is a fault of the driver: safe, latched, said once.
                with self._lock:
                    self.core.fail(f'driver error in the receiver ({exc!r})',
                                   time.monotonic_ns())
                    events = self.core.take_events()
                self._log(events)
                break

    def _publish(self, sample):
        self.samples.publish(sample.stamp_ns, sample.position, sample.velocity, sample.force,
                             sample.pressure_1, sample.pressure_2, sample.applied_voltage)

    # -- topics -> device ------------------------------------------------------------
    def _on_command(self, data):
        try:
            stamp_ns, voltage = cdr.command_voltage(data, contract.VALVE_NAME)
        except cdr.CdrError:
            self.malformed_commands += 1
            return
        with self._lock:
            self.core.on_command(voltage, stamp_ns, time.monotonic_ns())
            events = self.core.take_events()
        self._log(events)

    def _on_estop(self, request, response):
        return self._trigger(response, self.core.estop)

    def _on_reset_estop(self, request, response):
        return self._trigger(response, self.core.reset_estop)

    def _trigger(self, response, action):
        response.success, response.message = self._core_call(action)
        if not response.success:
            self.get_logger().warn(response.message)
        return response

    # -- diagnostics and shutdown ----------------------------------------------------
    def _log(self, events):
        logger = self.get_logger()
        for level, text in events:
            log(logger, level, text)

    def _publish_diagnostics(self):
        with self._lock:
            level, message, values = self.core.diagnostics(time.monotonic_ns())
        link = self._link
        state = self._state_machine.current_state[1]
        values.update(lifecycle_state=state,
                      commands_malformed=self.malformed_commands,
                      foreign_datagrams=link.foreign_datagrams if link else 0,
                      last_foreign_sender='%s:%d' % link.last_foreign
                      if link and link.last_foreign else '',
                      send_errors=link.send_errors if link else 0,
                      last_send_error=link.last_send_error if link else '')
        if state != 'active':
            message = f'{state}; {message}'
        if link and link.foreign_datagrams and level == 'ok':
            level, message = 'warn', 'datagrams from other addresses ignored'
        if self.malformed_commands and level == 'ok':
            level, message = 'warn', 'command messages that do not decode were dropped'
        self.diag_pub.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f'{self.get_name()}: device link', _LEVELS[level], message,
                               values)))

    def shutdown(self):
        """Stop the receiver and leave the device at 0 V with its output disabled (called
        once when the process stops; no lifecycle transition, the context may be gone)."""
        self._close_link()


def main(args=None):
    # As plant_node in realtime: a blocking write must not hold the receiver thread
    # (docs/hardware.md).
    prefer_asynchronous_publication()
    return run(DriverNode, args)


if __name__ == '__main__':
    sys.exit(main())
