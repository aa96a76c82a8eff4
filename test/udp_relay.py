"""A recording UDP relay between driver_node and device_emulator, for the ROS tests.

The driver's device address is :attr:`UdpRelay.driver_side` and the emulator's host address
is :attr:`UdpRelay.device_side`, so each sees the relay as its peer. The relay forwards
frames both ways and keeps (monotonic time, frame) of every frame each peer sent, so a test
sees every command frame the driver sent and the voltage the emulated valve applied. It can
also cut either direction, rewrite sensor frames and inject datagrams. Every socket is on
127.0.0.1.
"""
import select
import socket
import sys
import threading
import time

from pneumatic_plant import device_protocol as protocol
from pneumatic_plant.transport import free_udp_ports

LOOPBACK = '127.0.0.1'


class UdpRelay:
    """The wire between driver_node (port ``driver_port``) and device_emulator (port
    ``emulator_port``); either is chosen free when None.

    ``sensors`` and ``commands`` hold (monotonic time, frame) of every frame each peer sent;
    ``driven`` is set on the first enabled command frame at a non-zero voltage (cleared by
    :meth:`take_commands`). ``forward_sensors`` / ``forward_commands`` cut a direction;
    ``rewrite(data) -> [datagrams]`` replaces each sensor frame sent on to the driver.
    """

    def __init__(self, driver_port=None, emulator_port=None):
        chosen = iter(free_udp_ports(2, LOOPBACK))
        self.driver_port = driver_port or next(chosen)
        self.emulator_port = emulator_port or next(chosen)
        self.driver = (LOOPBACK, self.driver_port)
        self.emulator = (LOOPBACK, self.emulator_port)
        self.driver_side = self._bind()
        self.device_side = self._bind()
        self.sensors, self.commands = [], []
        self.forward_sensors = True
        self.forward_commands = True
        self.rewrite = None
        self.driven = threading.Event()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        # A test process that spins rclpy: let this thread take the GIL promptly.
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @staticmethod
    def _bind():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((LOOPBACK, 0))
        return s

    @property
    def ports(self):
        """(the driver's device_port, the emulator's host port)."""
        return self.driver_side.getsockname()[1], self.device_side.getsockname()[1]

    def _run(self):
        while not self._stop.is_set():
            ready, _, _ = select.select([self.driver_side, self.device_side], [], [], 0.05)
            for sock in ready:
                try:
                    data, sender = sock.recvfrom(2048)
                except OSError:          # an ICMP error from a peer that is gone
                    continue
                now = time.monotonic()
                if sock is self.device_side and sender == self.emulator:
                    with self._lock:
                        self.sensors.append((now, protocol.unpack_sensor(data)))
                        out = (self.rewrite(data) if self.rewrite else [data]) \
                            if self.forward_sensors else []
                    for datagram in out:
                        self._send(self.driver_side, datagram, self.driver)
                elif sock is self.driver_side and sender == self.driver:
                    frame = protocol.unpack_command(data)
                    with self._lock:
                        self.commands.append((now, frame))
                        forward = self.forward_commands
                    if frame.enabled and frame.voltage_mv:
                        self.driven.set()
                    if forward:
                        self._send(self.device_side, data, self.emulator)

    @staticmethod
    def _send(sock, data, address):
        try:
            sock.sendto(data, address)
        except OSError:                  # the peer is not there (yet, or any more)
            pass

    def inject(self, data):
        """Send ``data`` to the driver as if the device had sent it."""
        self.driver_side.sendto(data, self.driver)

    def since(self, t):
        """(sensor frames, command frames) recorded after monotonic time ``t``."""
        with self._lock:
            return ([f for s, f in self.sensors if s > t], [f for s, f in self.commands if s > t])

    def take_commands(self):
        """The command frames recorded since the last call (forgotten here), and clear
        ``driven``."""
        with self._lock:
            frames = [f for _, f in self.commands]
            self.commands, self.sensors = [], []
            self.driven.clear()
        return frames

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)
        sys.setswitchinterval(self._switch_interval)
        self.driver_side.close()
        self.device_side.close()
