"""Shell commands for a running axis that need no ros2cli (docs/hardware.md, "Commands").

``estop``, ``reset_estop``, ``lifecycle NODE [TRANSITION]``, ``param_get NODE [NAME...]``
and ``param_set NODE NAME VALUE``: each calls the node's standard service once, prints one
line and exits with :data:`~pneumatic_plant.commands.client.EXIT_OK` (0),
``EXIT_REFUSED`` (1, the node answered no), ``EXIT_USAGE`` (2) or ``EXIT_UNREACHABLE``
(3, no such service or no answer within ``--timeout``).
"""
