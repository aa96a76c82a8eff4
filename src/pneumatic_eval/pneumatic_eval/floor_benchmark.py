"""The floor under our loop: rclpy's own round trip in the loop's shape, with no work in it.

Two processes, as plant and controller: ``ping`` sends a sample as three raw messages
(the shape of ``state`` and both pressures) and ``pong`` answers with one once all three
of a sample are in (the command). Both use what our nodes use (EventsExecutor, raw
messages, frozen garbage collector, SCHED_FIFO 80 and 70 where permitted), and nothing
else runs: no simulator, no control law, no recorder, no reference. Two phases:

* ``realtime``: ping sends at 1 kHz from absolute deadlines (sleep, then the executor
  until 0.1 ms before the next one, as plant_node), best effort; round trip from the
  first publish of a sample to the answer: the floor under ``realtime.ours.latency_us``.
* ``handshake``: reliable, ping sends the next sample as soon as the answer is in, for the
  same time: samples per second is the ceiling of a lockstep run that does no work (the
  floor under ``lockstep.realtime_factor``, as that factor times 1000 samples per second).

In the realtime phase each side also measures its own CPU (``time.process_time``: all its
threads, DDS's included) between its first and last measured sample (ping: sent; pong:
answered), as cores = CPU s / wall s: the floor under ``realtime.ours.cpu.total``.

    python -m pneumatic_eval.floor_benchmark [--seconds 10] [--json FILE]

``bench --parts floor`` runs it and reports our figures as multiples of these.
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

PING_PRIORITY, PONG_PRIORITY = 80, 70      # as bench's plant and controller
TOPICS = ('floor/a', 'floor/b', 'floor/c')
ANSWER_TOPIC = 'floor/answer'
PERIOD_NS = 1_000_000
SPIN_MARGIN_NS = 100_000                   # plant_node's deadline_spin_margin
WARMUP = 500                               # samples left out of the figures
HANDSHAKE_MAX_RATE = 20_000                # samples per s allocated for the handshake
STALL_S = 5.0                              # s without an answer: the other side is gone


def _setup(priority):
    """rclpy, a node, an EventsExecutor; SCHED_FIFO if permitted (else a note)."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor

    from pneumatic_plant.node_support import freeze_garbage
    from pneumatic_plant.stop_signals import die_with_parent
    if not die_with_parent():        # run() names its own pid: SIGTERM (rclpy's shutdown)
        raise SystemExit('floor_benchmark: the bench that started this process is gone')
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        print(f'floor_benchmark: normal priority ({exc})', file=sys.stderr)
    rclpy.init(args=[])
    node = rclpy.create_node(f'floor_benchmark_{os.getpid()}')
    executor = EventsExecutor()
    executor.add_node(node)
    return rclpy, node, executor, freeze_garbage


def _qos(reliable):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT)


class CpuWindow:
    """The process's CPU (all threads: ``time.process_time``) over the wall time between
    the first and the last :meth:`mark`, in cores."""

    def __init__(self):
        self.first = self.last = None     # (wall s, CPU s)

    def mark(self):
        now = (time.monotonic(), time.process_time())
        if self.first is None:
            self.first = now
        self.last = now

    def cores(self):
        """CPU s / wall s between the first and last mark; None with fewer than two."""
        if self.first is None or self.last[0] <= self.first[0]:
            return None
        return (self.last[1] - self.first[1]) / (self.last[0] - self.first[0])


def _payloads(count):
    """Pre-encoded JointState bytes stamped 1..count ns (the sample number)."""
    from pneumatic_plant import cdr
    template = cdr.JointStateTemplate(['piston'], (1, 1, 1))
    return [template.pack(k, 0.1, 0.0, 0.0) for k in range(count + 1)]


def pong(seconds, reliable):
    """Answer every complete sample until ``seconds`` have passed."""
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState

    from pneumatic_plant import cdr
    rclpy, node, executor, freeze_garbage = _setup(PONG_PRIORITY)
    publisher = node.create_publisher(JointState, ANSWER_TOPIC, _qos(reliable))
    answer = cdr.JointStateTemplate(['valve'], (0, 0, 1))
    parts = {}
    cpu = CpuWindow()

    def on_part(bit, data):
        stamp = cdr.header_stamp_ns(data)
        got = parts.pop(stamp, 0) | bit
        if got == 7:
            publisher.publish(answer.pack(stamp, 0.0))
            if stamp > WARMUP:
                cpu.mark()
        else:
            parts[stamp] = got
    for k, topic in enumerate(TOPICS):
        node.create_subscription(JointState, topic, lambda data, b=1 << k: on_part(b, data),
                                 _qos(reliable), raw=True)
    freeze_garbage()
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):   # SIGTERM from run()
        pass
    rclpy.try_shutdown()
    return cpu.cores()


def ping(seconds, reliable):
    """Send samples (at 1 kHz, or each on the answer to the last with ``reliable``);
    returns the round trips in ns (realtime) or the answered samples per second."""
    from sensor_msgs.msg import JointState

    from pneumatic_plant import cdr
    rclpy, node, executor, freeze_garbage = _setup(PING_PRIORITY)
    rate = HANDSHAKE_MAX_RATE if reliable else 1000
    count = int(seconds * rate) + WARMUP
    payloads = _payloads(count)
    publishers = [node.create_publisher(JointState, t, _qos(reliable)) for t in TOPICS]
    sent, answered = np.zeros(count + 1, np.int64), np.zeros(count + 1, np.int64)

    def on_answer(data):
        stamp = cdr.header_stamp_ns(data)
        if 0 < stamp <= count and not answered[stamp]:
            answered[stamp] = time.monotonic_ns()
    node.create_subscription(JointState, ANSWER_TOPIC, on_answer, _qos(reliable), raw=True)
    wait_until = time.monotonic() + 30.0
    while not all(p.get_subscription_count() for p in publishers) or \
            not node.count_publishers(ANSWER_TOPIC):
        if time.monotonic() > wait_until:
            raise SystemExit('floor_benchmark: the pong process did not appear in 30 s')
        executor.spin_once(timeout_sec=0.05)
    for _ in range(20):                      # let the answer's subscription match too
        executor.spin_once(timeout_sec=0.05)
    freeze_garbage()
    start = time.monotonic_ns()
    steady_start = None
    cpu = CpuWindow()
    for k in range(1, count + 1):
        if reliable:
            asked = time.monotonic_ns()
            while k > 1 and not answered[k - 1]:
                executor.spin_once(timeout_sec=0.5)
                if time.monotonic_ns() - asked > STALL_S * 1e9:
                    raise SystemExit(f'floor_benchmark: no answer to sample {k - 1} in '
                                     f'{STALL_S:g} s')
            if k == WARMUP + 1:
                steady_start = time.monotonic_ns()
            elif steady_start is not None and time.monotonic_ns() - steady_start > seconds * 1e9:
                break
        else:
            deadline = start + k * PERIOD_NS
            while (remaining := deadline - time.monotonic_ns()) > SPIN_MARGIN_NS:
                executor.spin_once(timeout_sec=(remaining - SPIN_MARGIN_NS) * 1e-9)
            if remaining > 0:
                time.sleep(remaining * 1e-9)
        sent[k] = time.monotonic_ns()
        for publisher in publishers:
            publisher.publish(payloads[k])
        if k > WARMUP and not reliable:
            cpu.mark()
    end = time.monotonic_ns() + 200_000_000
    while time.monotonic_ns() < end:
        executor.spin_once(timeout_sec=0.05)
    rclpy.try_shutdown()
    if reliable:
        last = int(np.max(np.nonzero(answered)[0]))
        if steady_start is None or last <= WARMUP:
            raise SystemExit('floor_benchmark: too few answers for a figure')
        return (last - WARMUP) / ((answered[last] - steady_start) * 1e-9)
    steady = slice(WARMUP + 1, count + 1)
    ok = answered[steady] > 0
    if not ok.any():
        raise SystemExit('floor_benchmark: no sample was answered')
    return (answered[steady] - sent[steady])[ok], int(np.sum(~ok)), cpu.cores()


def figures(round_trips_ns, unanswered, handshakes_per_s, cpu_ping=None, cpu_pong=None):
    """The floor's figures: round trip (us), handshake rate, and each side's CPU (cores)
    over the realtime phase's measured samples (None when a side did not report it)."""
    us = round_trips_ns * 1e-3
    total = None if cpu_ping is None or cpu_pong is None else cpu_ping + cpu_pong
    return {'round_trip_us': {'p50': float(np.percentile(us, 50)),
                              'p99': float(np.percentile(us, 99)),
                              'max': float(np.max(us))},
            'late_share': float(np.mean(us > PERIOD_NS * 1e-3)),
            'unanswered': unanswered,
            'handshakes_per_s': handshakes_per_s,
            'lockstep_ceiling': handshakes_per_s / 1000.0,
            'cpu_cores': {'ping': cpu_ping, 'pong': cpu_pong, 'total': total}}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='floor_benchmark', description=__doc__.split('\n\n')[0])
    parser.add_argument('role', nargs='?', choices=('ping', 'pong'),
                        help='(internal) run one side; without it both run, as processes')
    parser.add_argument('--seconds', type=float, default=10.0, help='s of each phase')
    parser.add_argument('--reliable', action='store_true', help='(internal) the handshake')
    parser.add_argument('--json', type=Path, help='write the figures')
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error('--seconds must be > 0')
    if args.role == 'pong':
        print(json.dumps({'cpu_cores_pong': pong(args.seconds + 60.0, args.reliable)}))
        return 0
    if args.role == 'ping':
        result = ping(args.seconds, args.reliable)
        if args.reliable:
            print(json.dumps({'handshakes_per_s': result}))
        else:
            print(json.dumps({'round_trips_ns': result[0].tolist(), 'unanswered': result[1],
                              'cpu_cores_ping': result[2]}))
        return 0
    from .processes import ros_environment
    try:
        result = run(ros_environment(), args.seconds)
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return 1
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + '\n')
    return 0


def run(env, seconds=10.0):
    """Both phases, each as a ping and a pong process in ``env``; returns :func:`figures`."""
    import subprocess

    from pneumatic_plant.stop_signals import PARENT_PID_VARIABLE
    env = {**env, PARENT_PID_VARIABLE: str(os.getpid())}    # ping and pong die with us
    results = {}
    for reliable in (False, True):
        extra = ['--reliable'] if reliable else []
        command = [sys.executable, '-m', 'pneumatic_eval.floor_benchmark']
        pong_process = subprocess.Popen(command + ['pong', '--seconds', str(seconds)] + extra,
                                        env=env, stdout=subprocess.PIPE, text=True)
        pong_out = ''
        try:
            out = subprocess.run(command + ['ping', '--seconds', str(seconds)] + extra,
                                 env=env, capture_output=True, text=True,
                                 timeout=seconds + 120.0)
        except subprocess.TimeoutExpired:
            raise RuntimeError('floor_benchmark: the ping process did not finish') from None
        finally:
            pong_process.terminate()          # pong prints its CPU figure on the way out
            try:
                pong_out, _ = pong_process.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                pong_process.kill()
                pong_process.communicate()
        if out.returncode != 0:
            raise RuntimeError(f'floor_benchmark ping failed: {out.stderr.strip()[-500:]}')
        try:
            results.update(json.loads(out.stdout.strip().splitlines()[-1]))
        except (IndexError, ValueError):
            raise RuntimeError('floor_benchmark: the ping process printed no figures: '
                               f'{out.stdout.strip()[-300:]!r}') from None
        if not reliable:
            results['cpu_cores_pong'] = _last_json(pong_out).get('cpu_cores_pong')
    return figures(np.array(results['round_trips_ns']), results['unanswered'],
                   results['handshakes_per_s'], results.get('cpu_cores_ping'),
                   results.get('cpu_cores_pong'))


def _last_json(text):
    """The JSON object on the last line of ``text`` ({} when there is none)."""
    try:
        value = json.loads((text or '').strip().splitlines()[-1])
    except (IndexError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


if __name__ == '__main__':
    sys.exit(main())
