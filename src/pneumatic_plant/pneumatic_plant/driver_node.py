"""driver_node: the rig on the topic contract, in place of plant_node (docs/hardware.md).

Wires a :class:`pneumatic_plant.driver.DriverCore` to ROS: a receiver thread takes each
sensor frame from the UDP link (:class:`pneumatic_plant.transport.UdpTransport`), stamps it
with the ROS clock at receipt and publishes the accepted sample (``state`` + both chamber
pressures, one stamp); each ``valve/command`` goes to the device as a command frame that
echoes the sensor sequence of the sample it answers. Services ``estop`` and
``reset_estop`` (std_srvs/Trigger) latch and clear the safe state; ``/diagnostics`` carries
the counters and the link's status. The device's own clock (``device_time_s``) is kept for
diagnostics only; the core's timeouts run on the monotonic clock.
"""
import sys
import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from . import cdr, diagnostics, interfaces
from .driver import DriverCore, DriverSettings
from .node_support import (REALTIME_PARAMETERS, ParameterBinding, apply_realtime_settings,
                           prefer_asynchronous_publication, realtime_settings, run)
from .sample_publisher import SamplePublisher
from .transport import UdpTransport

GIL_SWITCH_INTERVAL = 1e-4   # s (sys.setswitchinterval): see DriverNode.__init__


#: Parameters fixed while the node runs (the socket is bound once).
NETWORK_PARAMETERS = ('local_address', 'local_port', 'device_address', 'device_port')

_LEVELS = {'ok': diagnostics.OK, 'warn': diagnostics.WARN, 'error': diagnostics.ERROR}


class DriverNode(Node):
    """The hardware driver; see the module docstring."""

    node_name = 'driver_node'

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self._binding = ParameterBinding(self, DriverSettings.from_parameters,
                                         on_change=self._on_settings,
                                         read_only=NETWORK_PARAMETERS + REALTIME_PARAMETERS)
        settings = self._binding.value
        self.transport = UdpTransport((settings.local_address, settings.local_port),
                                      (settings.device_address, settings.device_port))
        self._lock = threading.Lock()
        self.core = DriverCore(settings, self.transport.send)

        self.samples = SamplePublisher(self)
        self.diag_pub = self.create_publisher(
            diagnostics.DiagnosticArray, interfaces.DIAGNOSTICS_TOPIC, 10)
        # As plant_node's: best effort, raw bytes decoded by cdr.
        self.create_subscription(JointState, interfaces.COMMAND_TOPIC, self._on_command,
                                 interfaces.control_subscriber_qos(reliable=False, depth=100),
                                 raw=True)
        self.malformed_commands = 0     # command bytes that do not decode (dropped)
        self.create_service(Trigger, interfaces.ESTOP_SERVICE, self._on_estop)
        self.create_service(Trigger, interfaces.RESET_ESTOP_SERVICE, self._on_reset_estop)

        from rclpy.clock import Clock, ClockType
        self.create_timer(settings.diagnostics_period, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        values = self._binding.values
        apply_realtime_settings(self, *realtime_settings(values))   # before the thread
        # Two Python threads (the receiver and the executor's): a thread that waits for the
        # GIL gets it when the holder blocks, or after the switch interval, 5 ms by default,
        # which is five sensor frames. Measured on loopback at 1 kHz: frame gaps up to
        # 8 ms and 5 ms command timeouts with the default (docs/hardware.md).
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        self._stop = threading.Event()
        self._receiver = threading.Thread(target=self._receive_loop, name='driver_receiver',
                                          daemon=True)
        self._receiver.start()
        local = '%s:%d' % self.transport.local_address
        self.get_logger().info(
            f'device {settings.device_address}:{settings.device_port}, listening on {local}; '
            f'publishing {interfaces.STATE_TOPIC}, {", ".join(interfaces.PRESSURE_TOPICS)}')

    def _on_settings(self, settings):
        with self._lock:
            self.core.apply_settings(settings)

    # -- device -> topics ------------------------------------------------------------
    def _receive_loop(self):
        poll = min(0.005, self.core.settings.stale_timeout / 4.0)
        while not self._stop.is_set():
            try:
                data = self.transport.receive(poll)
            except OSError:      # the socket was closed at shutdown
                break
            now_ns = time.monotonic_ns()
            stamp_ns = self.get_clock().now().nanoseconds
            with self._lock:
                sample = (self.core.on_datagram(data, now_ns, stamp_ns)
                          if data is not None else None)
                self.core.poll(now_ns)
                events = self.core.take_events()
            try:
                if sample is not None:
                    self._publish(sample)
                self._log(events)
            except Exception:  # noqa: BLE001 - Ctrl-C shuts the context down first
                if not self.context.ok():
                    break
                raise

    def _publish(self, sample):
        self.samples.publish(sample.stamp_ns, sample.position, sample.velocity, sample.force,
                             sample.pressure_1, sample.pressure_2)

    # -- topics -> device ------------------------------------------------------------
    def _on_command(self, data):
        try:
            stamp_ns, voltage = cdr.command_voltage(data, interfaces.VALVE_NAME)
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
        with self._lock:
            response.success, response.message = action(time.monotonic_ns())
            events = self.core.take_events()
        self._log(events)
        if not response.success:
            self.get_logger().warn(response.message)
        return response

    # -- diagnostics and shutdown ----------------------------------------------------
    def _log(self, events):
        logger = self.get_logger()
        for level, text in events:   # one call site per severity (rclpy requires it)
            if level == 'error':
                logger.error(text)
            elif level == 'warn':
                logger.warn(text)
            else:
                logger.info(text)

    def _publish_diagnostics(self):
        with self._lock:
            level, message, values = self.core.diagnostics(time.monotonic_ns())
        values.update(commands_malformed=self.malformed_commands,
                      foreign_datagrams=self.transport.foreign_datagrams,
                      last_foreign_sender='%s:%d' % self.transport.last_foreign
                      if self.transport.last_foreign else '',
                      send_errors=self.transport.send_errors,
                      last_send_error=self.transport.last_send_error)
        if self.transport.foreign_datagrams and level == 'ok':
            level, message = 'warn', 'datagrams from other addresses ignored'
        if self.malformed_commands and level == 'ok':
            level, message = 'warn', 'command messages that do not decode were dropped'
        self.diag_pub.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f'{self.get_name()}: device link', _LEVELS[level], message,
                               values)))

    def shutdown(self):
        """Stop the receiver and leave the device at 0 V with its output disabled."""
        self._stop.set()
        self._receiver.join(timeout=1.0)
        with self._lock:
            self.core.release(time.monotonic_ns())
        self.transport.close()


def main(args=None):
    # As plant_node in realtime: a blocking write must not hold the receiver thread (it
    # did, for 5-8 ms now and then: frames and commands missed, docs/hardware.md).
    prefer_asynchronous_publication()
    return run(DriverNode, args)


if __name__ == '__main__':
    sys.exit(main())
