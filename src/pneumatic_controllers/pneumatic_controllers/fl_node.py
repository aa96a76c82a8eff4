"""fl_node: exact linearization, eqs. (9)-(16), on the topic contract.

The law is :mod:`pneumatic_controllers.feedback_linearization`; the ROS wiring is
:class:`pneumatic_controllers.controller_node.ControllerNode` with the law fixed (as
``controller_node --ros-args -p law:=fl -r __node:=fl_node``). Parameters: section
``fl_node`` and ``controller.*`` of config/nodes.yaml, and config/axis.yaml.
"""
import sys

from pneumatic_common.node_runtime import run

from .controller_node import ControllerNode


class FeedbackLinearizationNode(ControllerNode):
    node_name = 'fl_node'
    law_name = 'fl'       # pneumatic_controllers.laws: feedback_linearization.from_parameters


def main(args=None):
    return run(FeedbackLinearizationNode, args)


if __name__ == '__main__':
    sys.exit(main())
