"""Datagram links between the driver and the rig's I/O board.

The driver and the device emulator only use :class:`DatagramTransport` (send one frame,
receive one frame with a timeout, close), so a serial link (framing such as COBS over a
UART) can be added as another implementation without touching their logic.
"""
import errno
import ipaddress
import select
import socket
import time

from pneumatic_common.params import ConfigError


def free_udp_ports(count: int, address: str = '127.0.0.1') -> list[int]:
    """``count`` distinct UDP ports on ``address`` that were free a moment ago (bound to
    port 0 at once, then released): for two local peers whose ports no one else sets."""
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    try:
        for s in sockets:
            s.bind((address, 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


class DatagramTransport:
    """One frame per datagram, to and from one peer."""

    def send(self, data: bytes) -> None:
        """Send ``data`` (bytes) to the peer; never blocks for long, never raises on a
        transient link error (it is counted in ``send_errors``)."""
        raise NotImplementedError

    def receive(self, timeout: float) -> bytes | None:
        """The next datagram from the peer (bytes), or None after ``timeout`` s (0 = poll)."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


def resolve_ipv4(host: str, name: str) -> str:
    """``host`` (a dotted IPv4 address or a host name) -> dotted address; ConfigError names
    the parameter ``name`` when it cannot be resolved."""
    try:
        return str(ipaddress.IPv4Address(host))
    except ValueError:
        if not isinstance(host, str) or not host or all(c.isdigit() or c == '.' for c in host):
            raise ConfigError(f'parameter "{name}" = {host!r} is not an IPv4 address') from None
    try:
        return socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except (socket.gaierror, UnicodeError, IndexError) as exc:
        raise ConfigError(f'parameter "{name}" = {host!r} is not an IPv4 address or a '
                          f'resolvable host name') from exc


def check_port(port: int, name: str, allow_zero: bool = False) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not (
            (0 if allow_zero else 1) <= port <= 65535):
        low = 0 if allow_zero else 1
        raise ConfigError(f'parameter "{name}" = {port!r} must be an integer port in '
                          f'[{low}, 65535]')
    return port


class UdpTransport(DatagramTransport):
    """UDP socket bound to ``local`` that exchanges datagrams with ``remote`` only.

    Datagrams from any other address are discarded and counted in ``foreign_datagrams``
    (``last_foreign`` keeps the address of the last one, for diagnostics). The peer must
    send from the address and port it listens on.

    :param local: (host, port) to bind; port 0 = any free port (see :attr:`local_address`).
    :param remote: (host, port) of the peer.
    :param names: parameter names of (local host, local port, remote host, remote port),
        used in the ConfigError raised when an address is unusable.
    :raises ConfigError: an address that does not resolve, cannot be bound, or has no route.
    """

    def __init__(self, local: tuple[str, int], remote: tuple[str, int],
                 names: tuple[str, str, str, str] = ('local_address', 'local_port',
                                                     'device_address', 'device_port')) -> None:
        local_host = resolve_ipv4(local[0], names[0])
        local_port = check_port(local[1], names[1], allow_zero=True)
        remote_host = resolve_ipv4(remote[0], names[2])
        remote_port = check_port(remote[1], names[3])
        self.remote = (remote_host, remote_port)
        self.foreign_datagrams = 0
        self.last_foreign = None
        self.send_errors = 0
        self.last_send_error = ''
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.bind((local_host, local_port))
        except OSError as exc:
            self._socket.close()
            raise ConfigError(f'parameters "{names[0]}", "{names[1]}" = {local_host}:'
                              f'{local_port}: cannot bind ({exc.strerror})') from exc
        self._check_route(names)
        self._socket.setblocking(False)

    def _check_route(self, names):
        """ConfigError unless the kernel has a route from the bound address to the peer
        (connect() on a UDP socket sends nothing)."""
        local_host = self._socket.getsockname()[0]
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.bind((local_host, 0))
            probe.connect(self.remote)
        except OSError as exc:
            self._socket.close()
            raise ConfigError(
                f'parameters "{names[2]}", "{names[3]}" = {self.remote[0]}:{self.remote[1]}: '
                f'unreachable from {names[0]} {local_host} ({exc.strerror})') from exc
        finally:
            probe.close()

    @property
    def local_address(self) -> tuple[str, int]:
        """(host, port) actually bound."""
        return self._socket.getsockname()

    def send(self, data: bytes) -> None:
        try:
            self._socket.sendto(data, self.remote)
        except OSError as exc:  # ENOBUFS, ECONNREFUSED from an earlier ICMP, ...
            self.send_errors += 1
            self.last_send_error = exc.strerror or str(exc)

    def receive(self, timeout: float) -> bytes | None:
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            try:
                data, sender = self._socket.recvfrom(2048)
            except BlockingIOError:
                wait = deadline - time.monotonic()
                if wait <= 0.0 or not select.select([self._socket], [], [], wait)[0]:
                    return None
                continue
            except OSError as exc:
                if exc.errno in (errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH):
                    continue  # an ICMP error for an earlier send; no datagram
                raise
            if sender[:2] == self.remote:
                return data
            self.foreign_datagrams += 1
            self.last_foreign = sender[:2]

    def close(self) -> None:
        self._socket.close()
