"""stop_signals: SIGINT and SIGTERM request a stop and wake a waiting loop, never interrupt.

Each case runs in a child process (the handlers are process-wide; pytest keeps its own).
"""
import signal
import subprocess
import sys
import textwrap

import pytest

CHILD = textwrap.dedent('''
    import signal, sys, threading, time
    if sys.argv[1] == 'ignore_int':
        signal.signal(signal.SIGINT, signal.SIG_IGN)      # as a shell does for a background job
    from pneumatic_plant.stop_signals import take_over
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
