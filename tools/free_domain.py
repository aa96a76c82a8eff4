"""Run a command in a ROS domain (1..100) that no other run on this machine holds.

    python tools/free_domain.py --exec -- COMMAND [ARGS...]

The id is held by an exclusive lock on /tmp/pneumatic_axis_domains/<id>.lock, whose file
descriptor the command inherits: the domain stays taken until the command and every child
holding the descriptor have exited. The test suite uses the same allocator per test
(test/ros_harness.py), drawing from 101..200, so a test never meets a demo.
"""
import argparse
import fcntl
import os
import random
import sys

LOCK_DIR = '/tmp/pneumatic_axis_domains'


def acquire(first, last):
    """Lock and return (domain_id, open_file) for a free domain id in [first, last]."""
    os.makedirs(LOCK_DIR, exist_ok=True)
    ids = list(range(first, last + 1))
    random.shuffle(ids)
    for domain in ids:
        handle = open(os.path.join(LOCK_DIR, f'{domain}.lock'), 'a+')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f'no free ROS domain id in {first}..{last}')


if __name__ == '__main__':
    argv = sys.argv[1:]
    split = argv.index('--') if '--' in argv else len(argv)
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--first', type=int, default=1)
    parser.add_argument('--last', type=int, default=100)
    parser.add_argument('--exec', action='store_true', required=True)
    args = parser.parse_args(argv[:split])
    command = argv[split + 1:]
    if not command:
        parser.error('--exec needs a command after --')
    domain, handle = acquire(args.first, args.last)
    os.set_inheritable(handle.fileno(), True)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.execvp(command[0], command)
