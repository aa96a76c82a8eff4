"""processes: a node process does not outlive the process that started it (compare, bench),
however that one dies: it is told its parent's pid in its environment and arms Linux's
parent-death signal itself (stop_signals.take_over), no code running between fork and exec."""
import os
import select
import subprocess
import sys

import pytest

from pneumatic_common.stop_signals import PARENT_PID_VARIABLE
from pneumatic_eval.processes import NodeProcess

# The child: takes over the stop signals as every node's run() does, and waits for a stop
# a minute at most.
CHILD = '''
import os, threading

from pneumatic_common.stop_signals import PARENT_PID_VARIABLE, take_over
request = take_over()
print('inherited', os.environ.get(PARENT_PID_VARIABLE), flush=True)
stopped = threading.Event()
request.add_waker(stopped.set)
stopped.wait(60.0)
print('stopped by', request.signal.name if request.requested else None, flush=True)
'''

# The parent: starts the child, prints its pid, then waits.
PARENT = '''
import sys, time
from pathlib import Path
from pneumatic_eval.processes import NodeProcess
child = NodeProcess([sys.executable, '-c', sys.argv[2]], None, Path(sys.argv[1]))
print(child.pid, flush=True)
time.sleep(60)
'''


def test_a_node_process_is_told_its_parent_in_its_environment(tmp_path):
    child = NodeProcess([sys.executable, '-c', 'import os; print(os.environ.get('
                         f'{PARENT_PID_VARIABLE!r}))'], {'PATH': os.environ['PATH']},
                        tmp_path / 'env.log')
    assert child.wait(30) == 0
    assert child.output() == f'{os.getpid()}\n'


@pytest.mark.skipif(not hasattr(os, 'pidfd_open'), reason='needs Linux pidfd_open')
def test_a_node_process_gets_sigterm_when_its_parent_is_killed(tmp_path):
    log = tmp_path / 'child.log'
    parent = subprocess.Popen([sys.executable, '-c', PARENT, str(log), CHILD],
                              stdout=subprocess.PIPE, text=True)
    try:
        child_pid = int(parent.stdout.readline())
        child = os.pidfd_open(child_pid)
        readable, _, _ = select.select([child], [], [], 0.0)
        assert not readable                      # the child runs while its parent does
        parent.kill()                            # SIGKILL: the parent cleans nothing up
        parent.wait()
        readable, _, _ = select.select([child], [], [], 30.0)
        assert readable, 'the child outlived its parent'
        os.close(child)
        # a stop request, not a kill: the node's clean-up runs; not passed to its children
        assert log.read_text() == 'inherited None\nstopped by SIGTERM\n'
    finally:
        parent.kill()
        parent.wait()

