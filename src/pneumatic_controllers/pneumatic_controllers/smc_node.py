"""smc_node: sliding mode control, eqs. (17)-(22), on the topic contract.

The law is :mod:`pneumatic_controllers.sliding_mode`; the ROS wiring is
:class:`pneumatic_controllers.controller_node.ControllerNode`. Parameters: section
``smc_node`` and ``controller.*`` of config/nodes.yaml, and config/axis.yaml.
"""
import sys

from pneumatic_plant.node_support import run

from . import sliding_mode
from .controller_node import ControllerNode


class SlidingModeNode(ControllerNode):
    node_name = 'smc_node'
    build_law = staticmethod(sliding_mode.from_parameters)


def main(args=None):
    return run(SlidingModeNode, args)


if __name__ == '__main__':
    sys.exit(main())
