"""The floor under our loop: rclpy's own round trip in the loop's shape, with no work in it.

Two processes, as plant and controller: ``ping`` sends a sample as three raw messages
(the shape of ``state`` and both pressures) and ``pong`` answers with one once all three
of a sample are in (the command). Both use what our nodes use (EventsExecutor, raw
messages, frozen garbage collector, SCHED_FIFO 80 and 70 where permitted), and nothing
else runs: no simulator, no control law, no reference. Three phases:

* ``realtime``: ping sends at 1 kHz from absolute deadlines (sleep, then the executor
  until 0.1 ms before the next one, as plant_node), best effort; round trip from the
  first publish of a sample to the answer: the floor under ``realtime.ours.latency_us``.
* ``handshake``: reliable, ping sends the next sample as soon as the answer is in, for the
  same time: samples per second is the ceiling of a lockstep run that does no work (the
  floor under ``lockstep.realtime_factor``, as that factor times 1000 samples per second).
* ``recorded``: the realtime phase in the loop's whole message shape: every writer
  reliable with a 1000-deep history, pong's readers best effort (as the controller's),
  and a third process, ``recorder`` (SCHED_FIFO 85, as evaluator_node), taking all four
  topics reliably and keeping the bytes, as a recorder does before it writes: what the
  loop's messages cost with a recorder and no work.

In the realtime and recorded phases each side also measures its own CPU
(``time.process_time``: all its threads, DDS's included) between its first and last
measured sample (ping: sent; pong: answered; recorder: received), as cores = CPU s / wall
s: the floor under ``realtime.ours.cpu.total``.

    python -m pneumatic_eval.bench.floor [--seconds 10] [--json FILE]

``bench --parts floor`` runs it and reports our figures as multiples of these.
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

PING_PRIORITY, PONG_PRIORITY, RECORDER_PRIORITY = 80, 70, 85   # as plant, controller, recorder
PHASES = ('realtime', 'handshake', 'recorded')
RECORDED_DEPTH = 1000                      # history of the recorded phase's writers and recorder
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

    from pneumatic_common.node_runtime import freeze_garbage
    from pneumatic_common.stop_signals import die_with_parent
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


def _qos(reliable, depth=10):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT)


def _writer_qos(phase):
    return _qos(True, RECORDED_DEPTH) if phase == 'recorded' else _qos(phase == 'handshake')


def _reader_qos(phase):
    return _qos(phase == 'handshake')


def _serve(rclpy, executor, cpu, seconds):
    """Spin until ``seconds`` have passed or SIGTERM (rclpy's shutdown: run() sends it
    when ping is done); returns ``cpu``'s cores."""
    from rclpy.executors import ExternalShutdownException
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    rclpy.try_shutdown()
    return cpu.cores()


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
    from pneumatic_common import cdr_encode
    template = cdr_encode.JointStateTemplate(['piston'], (1, 1, 1))
    return [template.pack(k, 0.1, 0.0, 0.0) for k in range(count + 1)]


def pong(seconds, phase):
    """Answer every complete sample until ``seconds`` have passed."""
    from sensor_msgs.msg import JointState

    from pneumatic_common import cdr, cdr_encode
    rclpy, node, executor, freeze_garbage = _setup(PONG_PRIORITY)
    publisher = node.create_publisher(JointState, ANSWER_TOPIC, _writer_qos(phase))
    answer = cdr_encode.JointStateTemplate(['valve'], (0, 0, 1))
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
                                 _reader_qos(phase), raw=True)
    freeze_garbage()
    return _serve(rclpy, executor, cpu, seconds)


def recorder(seconds):
    """Take every message of the four topics reliably and keep its bytes (the recorded
    phase) until ``seconds`` have passed."""
    from sensor_msgs.msg import JointState

    from pneumatic_common import cdr
    rclpy, node, executor, freeze_garbage = _setup(RECORDER_PRIORITY)
    kept = []
    cpu = CpuWindow()

    def on_message(data):
        kept.append(data)
        if cdr.header_stamp_ns(data) > WARMUP:
            cpu.mark()
    for topic in (*TOPICS, ANSWER_TOPIC):
        node.create_subscription(JointState, topic, on_message, _qos(True, RECORDED_DEPTH),
                                 raw=True)
    freeze_garbage()
    return _serve(rclpy, executor, cpu, seconds)


def ping(seconds, phase):
    """Send samples (at 1 kHz, or in the handshake phase each on the answer to the last);
    returns the round trips in ns, the unanswered samples and ping's CPU in cores (realtime,
    recorded) or the answered samples per second (handshake)."""
    from sensor_msgs.msg import JointState

    from pneumatic_common import cdr
    rclpy, node, executor, freeze_garbage = _setup(PING_PRIORITY)
    reliable = phase == 'handshake'
    readers = 2 if phase == 'recorded' else 1      # pong (and the recorder)
    rate = HANDSHAKE_MAX_RATE if reliable else 1000
    count = int(seconds * rate) + WARMUP
    payloads = _payloads(count)
    publishers = [node.create_publisher(JointState, t, _writer_qos(phase)) for t in TOPICS]
    sent, answered = np.zeros(count + 1, np.int64), np.zeros(count + 1, np.int64)

    def on_answer(data):
        stamp = cdr.header_stamp_ns(data)
        if 0 < stamp <= count and not answered[stamp]:
            answered[stamp] = time.monotonic_ns()
    node.create_subscription(JointState, ANSWER_TOPIC, on_answer, _reader_qos(phase), raw=True)
    wait_until = time.monotonic() + 30.0
    while not all(p.get_subscription_count() >= readers for p in publishers) or \
            not node.count_publishers(ANSWER_TOPIC):
        if time.monotonic() > wait_until:
            raise SystemExit('floor_benchmark: the other processes did not appear in 30 s')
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


def figures(round_trips_ns, unanswered, handshakes_per_s, cpu_ping=None, cpu_pong=None,
            recorded=None):
    """The floor's figures: round trip (us), handshake rate, and each side's CPU (cores)
    over the realtime phase's measured samples (None when a side did not report it);
    ``recorded``: the recorded phase's ``(round_trips_ns, unanswered, cpu_ping, cpu_pong,
    cpu_recorder)``, or None when it did not run."""
    result = {**_realtime_figures(round_trips_ns, unanswered, {'ping': cpu_ping,
                                                                'pong': cpu_pong}),
              'handshakes_per_s': handshakes_per_s,
              'lockstep_ceiling': handshakes_per_s / 1000.0}
    if recorded is not None:
        trips, missing, ping_cores, pong_cores, recorder_cores = recorded
        result['recorded'] = _realtime_figures(trips, missing, {
            'ping': ping_cores, 'pong': pong_cores, 'recorder': recorder_cores})
    return result


def _realtime_figures(round_trips_ns, unanswered, cpu):
    us = round_trips_ns * 1e-3
    total = None if any(v is None for v in cpu.values()) else sum(cpu.values())
    return {'round_trip_us': {'p50': float(np.percentile(us, 50)),
                              'p99': float(np.percentile(us, 99)),
                              'max': float(np.max(us))},
            'late_share': float(np.mean(us > PERIOD_NS * 1e-3)),
            'unanswered': unanswered,
            'cpu_cores': {**cpu, 'total': total}}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='floor_benchmark', description=__doc__.split('\n\n')[0])
    parser.add_argument('role', nargs='?', choices=('ping', 'pong', 'recorder'),
                        help='(internal) run one side; without it all run, as processes')
    parser.add_argument('--seconds', type=float, default=10.0, help='s of each phase')
    parser.add_argument('--phase', choices=PHASES, default='realtime', help='(internal)')
    parser.add_argument('--json', type=Path, help='write the figures')
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error('--seconds must be > 0')
    if args.role == 'pong':
        print(json.dumps({'cpu_cores_pong': pong(args.seconds + 60.0, args.phase)}))
        return 0
    if args.role == 'recorder':
        print(json.dumps({'cpu_cores_recorder': recorder(args.seconds + 60.0)}))
        return 0
    if args.role == 'ping':
        result = ping(args.seconds, args.phase)
        if args.phase == 'handshake':
            print(json.dumps({'handshakes_per_s': result}))
        else:
            print(json.dumps({'round_trips_ns': result[0].tolist(), 'unanswered': result[1],
                              'cpu_cores_ping': result[2]}))
        return 0
    from ..processes import ros_environment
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
    """The three phases, each as processes in ``env``; returns :func:`figures`."""
    from pneumatic_common.stop_signals import PARENT_PID_VARIABLE
    env = {**env, PARENT_PID_VARIABLE: str(os.getpid())}    # they die with us
    results = {phase: _run_phase(env, seconds, phase) for phase in PHASES}
    realtime, recorded = results['realtime'], results['recorded']
    return figures(np.array(realtime['round_trips_ns']), realtime['unanswered'],
                   results['handshake']['handshakes_per_s'], realtime.get('cpu_cores_ping'),
                   realtime.get('cpu_cores_pong'),
                   recorded=(np.array(recorded['round_trips_ns']), recorded['unanswered'],
                             recorded.get('cpu_cores_ping'), recorded.get('cpu_cores_pong'),
                             recorded.get('cpu_cores_recorder')))


def _run_phase(env, seconds, phase):
    """One phase: pong (and the recorder) started, ping run to its end, then the others
    stopped (SIGTERM: each prints its CPU figure on the way out); ping's JSON with theirs."""
    import subprocess
    command = [sys.executable, '-m', 'pneumatic_eval.bench.floor']
    args = ['--seconds', str(seconds), '--phase', phase]
    roles = ('pong', 'recorder') if phase == 'recorded' else ('pong',)
    others = [subprocess.Popen(command + [role] + args, env=env, stdout=subprocess.PIPE,
                               text=True) for role in roles]
    outputs = []
    try:
        out = subprocess.run(command + ['ping'] + args, env=env, capture_output=True,
                             text=True, timeout=seconds + 120.0)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f'floor_benchmark: the ping process did not finish ({phase})') from None
    finally:
        for process in others:
            process.terminate()
        for process in others:
            try:
                outputs.append(process.communicate(timeout=10)[0])
            except subprocess.TimeoutExpired:
                process.kill()
                process.communicate()
    if out.returncode != 0:
        raise RuntimeError(f'floor_benchmark ping failed ({phase}): {out.stderr.strip()[-500:]}')
    try:
        result = json.loads(out.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        raise RuntimeError('floor_benchmark: the ping process printed no figures: '
                           f'{out.stdout.strip()[-300:]!r}') from None
    for text in outputs:
        result.update(_last_json(text))
    return result


def _last_json(text):
    """The JSON object on the last line of ``text`` ({} when there is none)."""
    try:
        value = json.loads((text or '').strip().splitlines()[-1])
    except (IndexError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


if __name__ == '__main__':
    sys.exit(main())
