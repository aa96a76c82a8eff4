"""``estop`` and ``reset_estop``: the driver's latch from a shell (std_srvs/Trigger).

    ros2 run pneumatic_plant estop [--namespace /axis2] [--timeout 10]
    ros2 run pneumatic_plant reset_estop

The answer of driver_node is printed; exit 0 when it succeeded, 1 when it refused
(a reset while the sensor stream is stale), 3 when no driver answered in time.
"""
import sys

from std_srvs.srv import Trigger

from pneumatic_common import contract

from .client import CommandError, main_of


def _trigger(service: str):
    def action(session, options):
        response = session.call(Trigger, service, Trigger.Request())
        name = session.resolve(service)
        if not response.success:
            reason = response.message.removeprefix('refused: ')
            raise CommandError(f'{name} refused: {reason}')
        return f'{name}: {response.message}'
    return action


def main_estop(args=None) -> int:
    return main_of('estop', 'Latch the driver\'s e-stop: valve at 0 V, output disabled, '
                   'until reset_estop.', lambda p: None, _trigger(contract.ESTOP_SERVICE),
                   args)


def main_reset_estop(args=None) -> int:
    return main_of('reset_estop', 'Clear the driver\'s e-stop and latched fault (refused '
                   'while the sensor stream is stale).', lambda p: None,
                   _trigger(contract.RESET_ESTOP_SERVICE), args)


if __name__ == '__main__':
    sys.exit(main_estop())
