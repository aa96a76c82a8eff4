"""pid_node: PID position control, eq. (8), on the topic contract.

The law is :mod:`pneumatic_controllers.pid`; the ROS wiring is
:class:`pneumatic_controllers.controller_node.ControllerNode` with the law fixed (as
``controller_node --ros-args -p law:=pid -r __node:=pid_node``). Parameters: section
``pid_node`` and ``controller.*`` of config/nodes.yaml, and config/axis.yaml.
"""
import sys

from pneumatic_common.node_runtime import run

from .controller_node import ControllerNode


class PidNode(ControllerNode):
    node_name = 'pid_node'
    law_name = 'pid'       # pneumatic_controllers.laws: pid.from_parameters


def main(args=None):
    return run(PidNode, args)


if __name__ == '__main__':
    sys.exit(main())
