"""``lifecycle NODE [TRANSITION]``: a managed node's state, or one transition, from a shell.

    ros2 run pneumatic_plant lifecycle driver_node              # its state
    ros2 run pneumatic_plant lifecycle driver_node configure    # or activate, deactivate,
                                                                # cleanup, shutdown

The standard lifecycle services (``NODE/get_state``, ``NODE/get_available_transitions``,
``NODE/change_state``), so it works with any managed node, as ``ros2 lifecycle`` does.
Prints ``NODE: TRANSITION: FROM -> TO`` and exits 0; a transition not available in the
current state, or one the node fails, exits 1 with the state it is in (and the node's own
error message, when its log reaches /rosout in time); no such node in time exits 3.
"""
import sys

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rcl_interfaces.msg import Log
from rclpy.qos import QoSProfile, ReliabilityPolicy

from .client import CommandError, main_of

TRANSITIONS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')

#: s to wait, after a failed transition, for the node's error message on /rosout.
LOG_WAIT = 1.0


def _add_arguments(p):
    p.add_argument('node', help='the managed node, e.g. driver_node or /axis2/driver_node')
    p.add_argument('transition', nargs='?', default='get', choices=('get',) + TRANSITIONS,
                   help='what to do (default: get, print the state)')


def _state(session, node):
    return session.call(GetState, f'{node}/get_state', GetState.Request()).current_state.label


def _action(session, options):
    node = session.resolve(options.node)
    before = _state(session, node)
    if options.transition == 'get':
        return f'{node}: {before}'
    available = session.call(GetAvailableTransitions, f'{node}/get_available_transitions',
                             GetAvailableTransitions.Request()).available_transitions
    labels = [t.transition.label for t in available]
    if options.transition not in labels:
        raise CommandError(f'{node}: cannot {options.transition} from {before!r} '
                           f'(available: {", ".join(labels) or "none"})')
    errors = []
    logger = node.lstrip('/').replace('/', '.')
    session.node.create_subscription(
        Log, '/rosout',
        lambda msg: errors.append(msg.msg) if msg.name == logger and msg.level >= Log.ERROR
        else None,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    request = ChangeState.Request(transition=Transition(label=options.transition))
    response = session.call(ChangeState, f'{node}/change_state', request)
    after = _state(session, node)
    if not response.success:
        session.spin_until(lambda: bool(errors), LOG_WAIT)
        why = f': {errors[-1]}' if errors else ' (the node\'s log says why)'
        raise CommandError(f'{node}: {options.transition} failed, state {after!r}{why}')
    return f'{node}: {options.transition}: {before} -> {after}'


def main(args=None) -> int:
    return main_of('lifecycle', 'Get the state of a managed (lifecycle) node or make one '
                   'transition.', _add_arguments, _action, args)


if __name__ == '__main__':
    sys.exit(main())
