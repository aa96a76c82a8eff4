"""Print a ROS domain id (1..100) that no other run on this machine holds right now.

Each id is held through an exclusive lock on /tmp/pneumatic_axis_domains/<id>.lock by the
process that passes --hold PID (the default: the parent shell); the test suite uses the same
allocator per test (test/ros_harness.py), drawing from 101..200 so a suite never meets a demo.
"""
import argparse
import fcntl
import os
import random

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
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--first', type=int, default=1)
    parser.add_argument('--last', type=int, default=100)
    args = parser.parse_args()
    domain, _ = acquire(args.first, args.last)
    print(domain)
