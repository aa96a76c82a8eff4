"""The driver's safety state: activation, the e-stop latch and the fault latch (ROS-free).

:class:`SafetyStates` is the part of :class:`pneumatic_plant.driver.DriverCore` that decides
whether the valve may be driven. The rules (docs/hardware.md):

* The core starts inactive: every valid frame is answered with 0 V and ENABLE clear and
  every command is blocked until :meth:`SafetyStates.activate` (the node's lifecycle
  ``activate``); :meth:`SafetyStates.deactivate` returns to that at once.
* Latches: an e-stop, and a fault (the stale sensor stream, or the driver's own), hold the
  valve at 0 V with ENABLE clear until :meth:`SafetyStates.reset_estop`, which is refused
  unless a valid sensor frame arrived within ``stale_timeout``.

It uses the core's settings, command guard, events and safe frame (``_send_safe``).
"""
from __future__ import annotations


class SafetyStates:
    """Activation and latches of :class:`pneumatic_plant.driver.DriverCore` (a base class)."""

    def _init_safety(self) -> None:
        self.active = False            # the valve may be driven (lifecycle state active)
        self.estopped = False
        self.fault = None              # latched fault (text) or None

    @property
    def holding(self) -> bool:
        """True while the valve is held at 0 V with ENABLE clear (inactive or latched)."""
        return not self.active or self.estopped or bool(self.fault)

    def fresh(self, now_ns: int) -> bool:
        """True if a valid sensor frame arrived within ``stale_timeout``."""
        return self.last_valid_ns is not None and \
            now_ns - self.last_valid_ns <= self.settings.stale_timeout * 1e9

    # -- lifecycle -------------------------------------------------------------------
    def activate(self, now_ns: int) -> tuple[bool, str]:
        """Allow the valve to be driven: the operator's explicit start.

        Refused while the e-stop is latched (only :meth:`reset_estop` clears it) or when no
        valid sensor frame arrived within ``stale_timeout``; a latched fault is cleared, as
        by :meth:`reset_estop`. Returns (success, message). Until the first command the
        device gets 0 V, enabled (the keep-alive)."""
        if self.estopped:
            return False, 'activate refused: e-stop latched; call reset_estop first'
        if not self.fresh(now_ns):
            return False, ('activate refused: no valid sensor frame for more than '
                           f'{self.settings.stale_timeout:g} s; restore the device link first')
        cleared = f' (cleared: {self.fault})' if self.fault else ''
        self.active = True
        self.fault = None
        self.guard.reset()
        self._last_forwarded_ns = None
        message = f'active: valve commands are forwarded{cleared}'
        self._event('info', message)
        return True, message

    def deactivate(self, now_ns: int) -> tuple[bool, str]:
        """Hold the valve at 0 V with ENABLE clear, now and for every later sample, until
        :meth:`activate`. Returns (True, message)."""
        self.active = False
        self._send_safe(now_ns)
        message = 'inactive: valve at 0 V, output disabled until activate'
        self._event('info', message)
        return True, message

    def fail(self, reason: str, now_ns: int) -> None:
        """Latch a fault of the driver itself (``reason``): 0 V, output disabled, until
        :meth:`reset_estop`."""
        self.fault = self.fault or reason
        self._send_safe(now_ns)
        self._event('error', f'{reason}: valve at 0 V, output disabled (latched)')

    # -- e-stop ----------------------------------------------------------------------
    def estop(self, now_ns: int) -> tuple[bool, str]:
        """Latch the e-stop: 0 V, output disabled, now and for every later sample."""
        self.estopped = True
        self.counters.estops += 1
        self._send_safe(now_ns)
        message = 'e-stop latched: valve at 0 V, output disabled until reset_estop'
        self._event('warn', message)
        return True, message

    def reset_estop(self, now_ns: int) -> tuple[bool, str]:
        """Clear the e-stop and a latched fault, if the sensor stream is fresh.

        Returns (success, message)."""
        if not self.estopped and not self.fault:
            return True, 'nothing latched'
        if not self.fresh(now_ns):
            return False, ('refused: no valid sensor frame for more than '
                           f'{self.settings.stale_timeout:g} s; restore the device link first')
        cleared = ', '.join(filter(None, ('e-stop' if self.estopped else '', self.fault)))
        self.estopped, self.fault = False, None
        self.guard.reset()
        self._last_forwarded_ns = None
        message = (f'reset ({cleared}): commands are forwarded again' if self.active else
                   f'reset ({cleared}): the valve stays disabled until activate')
        self._event('info', message)
        return True, message
