"""stop_signals: SIGINT and SIGTERM request a stop and wake a waiting loop, never interrupt.

Each case runs in a child process (the handlers are process-wide; pytest keeps its own).
"""
import os
import signal
import subprocess
import sys
import textwrap

import pytest

CHILD = textwrap.dedent('''
    import signal, sys, threading, time
    if sys.argv[1] == 'ignore_int':
        signal.signal(signal.SIGINT, signal.SIG_IGN)      # as a shell does for a background job
    from pneumatic_common.stop_signals import take_over
    request = take_over()
    assert take_over() is request
    woken = threading.Event()
    request.add_waker(woken.set)
    print('ready', flush=True)
    # A wait in C with the GIL released, as an executor's: only the waker can end it early.
    woken.wait(60.0)
    print('stopped by', signal.Signals(request.signal).name if request.requested else None,
          flush=True)
    sys.stdin.readline()          # the test sends a second signal meanwhile, then a line
    print('clean-up done', flush=True)
''')


def start(mode):
    process = subprocess.Popen([sys.executable, '-c', CHILD, mode], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert process.stdout.readline() == 'ready\n'
    return process


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_requests_the_stop_wakes_the_wait_and_a_second_changes_nothing(sig):
    process = start('default')
    process.send_signal(sig)
    assert process.stdout.readline() == f'stopped by {sig.name}\n'
    process.send_signal(sig)                  # during the clean-up: no interruption
    out, _ = process.communicate('\n', timeout=30)
    assert out == 'clean-up done\n' and process.returncode == 0


def test_a_signal_ignored_at_start_stays_ignored():
    process = start('ignore_int')
    process.send_signal(signal.SIGINT)
    process.send_signal(signal.SIGTERM)
    assert process.stdout.readline() == 'stopped by SIGTERM\n'
    out, _ = process.communicate('\n', timeout=30)
    assert out == 'clean-up done\n' and process.returncode == 0


ORPHAN = textwrap.dedent('''
    import os
    from pneumatic_common.stop_signals import PARENT_PID_VARIABLE, take_over
    request = take_over()
    print(request.signal.name if request.requested else None,
          os.environ.get(PARENT_PID_VARIABLE), flush=True)
''')


@pytest.mark.parametrize('parent', ['ours', 'gone', 'unset'])
def test_a_process_whose_starter_is_already_gone_stops_at_once(parent):
    """The starter named in PNEUMATIC_PARENT_PID is not the parent (it died before the
    child armed the parent-death signal; the child was adopted): a stop request at once.
    The variable is consumed either way (a node's own children are not told of it)."""
    env = dict(os.environ)
    env.pop('PNEUMATIC_PARENT_PID', None)
    if parent != 'unset':      # 'gone': pid 1, the init process, not the child's parent
        env['PNEUMATIC_PARENT_PID'] = str(os.getpid() if parent == 'ours' else 1)
    out = subprocess.run([sys.executable, '-c', ORPHAN], env=env, capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ('SIGTERM None\n' if parent == 'gone' else 'None None\n')
