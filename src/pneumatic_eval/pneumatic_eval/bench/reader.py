"""Read-speed benchmark of :mod:`pneumatic_eval.bag_reader` on a synthetic bag (and the
rosbags baseline reader that ``bench`` uses too).

    python -m pneumatic_eval.bench.reader [--duration 600] [--bag DIR] [--no-rosbags]

Writes a synthetic 1 kHz trial (:mod:`pneumatic_eval.synthetic`: state, two pressures,
command, /clock, reference) with the recorder unless ``--bag`` names an existing one, then
prints the messages per second of bag_reader and of rosbags deserializing every message.
"""
import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from .. import synthetic
from ..bag_reader import BagError, Topics, read_bag


def rosbags_rate(bag, topics, time_limit):
    """rosbags deserializing every message of ``topics`` from the bag's start, for at most
    ``time_limit`` s (None: all): (messages, failed, seconds, complete)."""
    from rosbags.highlevel import AnyReader
    count = failed = 0
    complete = True
    started = time.perf_counter()
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic in topics]
        for connection, _, raw in reader.messages(connections=connections):
            try:
                reader.deserialize(raw, connection.msgtype)
                count += 1
            except Exception:  # noqa: BLE001 - counted; the speed is what is measured
                failed += 1
            if time_limit is not None and (count + failed) % 1000 == 0 and \
                    time.perf_counter() - started > time_limit:
                complete = False
                break
    return count, failed, time.perf_counter() - started, complete


def benchmark_reader(path, topics=Topics(), namespace=None, compare_rosbags=True):
    """Read speed on the bag at ``path``: bag_reader against rosbags deserializing each.

    :returns: {'messages': n, 'seconds': s, 'messages_per_second': r, and the same with a
        ``rosbags_`` prefix when ``compare_rosbags``}; both read the same topics.
    """
    recording = read_bag(path, topics, namespace)
    result = {'bag': str(path), 'messages': recording.messages_read,
              'seconds': recording.read_seconds,
              'messages_per_second': recording.messages_per_second,
              'bytes': sum(f.stat().st_size for f in recording.files)}
    if compare_rosbags:
        count, failed, seconds, _ = rosbags_rate(path, set(recording.topics.values()), None)
        result.update(rosbags_messages=count, rosbags_failed=failed, rosbags_seconds=seconds,
                      rosbags_messages_per_second=(count + failed) / seconds)
        result['speedup'] = result['messages_per_second'] / result['rosbags_messages_per_second']
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(prog='reader_benchmark', description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='s of synthetic trial')
    parser.add_argument('--bag', help='read this bag instead of writing a synthetic one')
    parser.add_argument('--no-rosbags', action='store_true', help='skip the rosbags reading')
    parser.add_argument('--json', help='write the figures to this file too')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='reader_benchmark_') as tmp:
        bag = Path(args.bag) if args.bag else Path(tmp) / 'synthetic'
        if not args.bag:
            started = time.perf_counter()
            recorder = synthetic.write_synthetic_bag(bag, duration_s=args.duration)
            size_mb = recorder.path.stat().st_size / 1e6
            print(f'wrote {recorder.message_count} messages ({args.duration:g} s at 1 kHz) in '
                  f'{time.perf_counter() - started:.1f} s: {size_mb:.1f} MB')
        try:
            result = benchmark_reader(bag, compare_rosbags=not args.no_rosbags)
        except BagError as exc:
            print(f'reader_benchmark: {exc}', file=sys.stderr)
            return 1
    print(f'bag_reader: {result["messages"]} messages in {result["seconds"]:.2f} s = '
          f'{result["messages_per_second"]:,.0f} msg/s')
    if 'rosbags_seconds' in result:
        print(f'rosbags (deserializing each): {result["rosbags_messages"]} messages '
              f'({result["rosbags_failed"]} failed) in {result["rosbags_seconds"]:.1f} s = '
              f'{result["rosbags_messages_per_second"]:,.0f} msg/s; '
              f'bag_reader is {result["speedup"]:.0f}x faster')
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
