"""processes: a node process does not outlive the process that started it (compare, bench),
however that one dies."""
import os
import select
import subprocess
import sys

import pytest

# The parent: starts a child that would sleep a minute, prints its pid, then waits.
PARENT = '''
import sys, time
from pathlib import Path
from pneumatic_eval.processes import NodeProcess
child = NodeProcess([sys.executable, '-c', 'import time; time.sleep(60)'], None,
                    Path(sys.argv[1]))
print(child.pid, flush=True)
time.sleep(60)
'''


@pytest.mark.skipif(not hasattr(os, 'pidfd_open'), reason='needs Linux pidfd_open')
def test_a_node_process_gets_sigterm_when_its_parent_is_killed(tmp_path):
    parent = subprocess.Popen([sys.executable, '-c', PARENT, str(tmp_path / 'child.log')],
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
    finally:
        parent.kill()
        parent.wait()

