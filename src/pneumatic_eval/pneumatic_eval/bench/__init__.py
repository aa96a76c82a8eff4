"""bench: performance figures of this machine's 1 kHz loop (``ros2 run pneumatic_eval bench``).

One concern per module: :mod:`.cli` (command line and orchestration of the parts),
:mod:`.realtime` (the realtime part: nodes, windows, the bag's tracking), :mod:`.parts`
(lockstep, offline and analysis parts), :mod:`.stats` (statistics and /proc accounting),
:mod:`.diagnostics` (the /diagnostics watcher), :mod:`.load` (busy processes for
``--load N``), :mod:`.report` (targets and the table), :mod:`.floor` (rclpy's own floor,
``python -m pneumatic_eval.bench.floor``) and :mod:`.reader` (the bag reader's speed,
``python -m pneumatic_eval.bench.reader``).
"""
