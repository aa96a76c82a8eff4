"""smc_node: sliding mode control, eqs. (17)-(22), on the topic contract.

The law is :mod:`pneumatic_controllers.sliding_mode`; the ROS wiring is
:class:`pneumatic_controllers.controller_node.ControllerNode` with the law fixed (as
``controller_node --ros-args -p law:=smc -r __node:=smc_node``). Parameters: section
``smc_node`` and ``controller.*`` of config/nodes.yaml, and config/axis.yaml.
"""
import sys

from pneumatic_common.node_runtime import run

from .controller_node import ControllerNode


class SlidingModeNode(ControllerNode):
    node_name = 'smc_node'
    law_name = 'smc'       # pneumatic_controllers.laws: sliding_mode.from_parameters


def main(args=None):
    return run(SlidingModeNode, args)


if __name__ == '__main__':
    sys.exit(main())
