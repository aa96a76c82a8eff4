"""analyze: the metrics of recorded trials, side by side, and the paper's figures.

    ros2 run pneumatic_eval analyze BAG [BAG ...] [--plots DIR] [--json FILE] [-v]
        [--labels A,B,...] [--namespace NS] [--state-topic T] [--params-file F] [-q]

Each BAG is a bag directory (or its .mcap file) recorded by ``evaluator_node`` or by
``ros2 bag record`` of the contract topics. The index is computed by the same function the
evaluator node uses online (:func:`pneumatic_eval.trial.evaluate`), with C_max and
voltage_max from config/axis.yaml (or ``--params-file``). A bag that cannot be read gets a
one-line message on stderr; the exit code is then 1 (2 for bad options or parameters).
"""
import argparse
import json
import sys
from pathlib import Path

from pneumatic_plant import interfaces
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.params import ConfigError, default_files, load_parameters

from . import bag_reader, metrics, trial
from .bag_reader import BagError, Topics
from .json_finite import finite

NODE_NAME = 'evaluator_node'

#: (row label, how to show a TrialMetrics / result) of the table.
ROWS = (
    ('I(e,u)', lambda m: f'{m.I_eu:.6g}'),
    ('RMS error [mm]', lambda m: f'{m.rms_error_m * 1e3:.4f}'),
    ('max |e| [mm]', lambda m: f'{m.max_abs_error_m * 1e3:.4f}'),
    ('steady max |e| [mm]', lambda m: f'{m.steady_max_abs_error_m * 1e3:.4f}'),
    ('RMS voltage [V]', lambda m: f'{m.rms_voltage_v:.4f}'),
    ('max |V| [V]', lambda m: f'{m.max_abs_voltage_v:.4f}'),
    ('samples', lambda m: str(m.samples)),
    ('duration [s]', lambda m: f'{m.duration_s:.3f}'),
    ('unmatched commands', lambda m: str(m.unmatched_command)),
    ('uncovered reference', lambda m: str(m.uncovered_reference)),
    ('NaN/inf positions', lambda m: str(m.non_finite_position)),
    ('NaN/inf voltages', lambda m: str(m.non_finite_voltage)),
)


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='analyze', description='Metrics (I(e,u), tracking errors) and figures of '
                                    'recorded trials.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--plots', metavar='DIR', help='write the figures (PNG) under DIR')
    parser.add_argument('--json', metavar='FILE', help='write the results as JSON')
    parser.add_argument('--namespace', help="the axis' namespace (default: found in the bag)")
    parser.add_argument('--state-topic', default=interfaces.STATE_TOPIC)
    parser.add_argument('--pressure-topics', nargs=2, default=list(interfaces.PRESSURE_TOPICS),
                        metavar=('CHAMBER_1', 'CHAMBER_2'))
    parser.add_argument('--command-topic', default=interfaces.COMMAND_TOPIC)
    parser.add_argument('--reference-topic', default=interfaces.REFERENCE_TOPIC)
    parser.add_argument('--params-file', action='append', default=[], metavar='FILE',
                        help='parameter file read after config/ (repeatable)')
    parser.add_argument('--steady-state-after', type=float, metavar='S',
                        help=f's after which max |e| is steady (default: the evaluator_node '
                             f'parameter, {metrics.STEADY_STATE_AFTER:g})')
    parser.add_argument('--labels', metavar='A,B,...',
                        help='names of the bags in the table and figures (default: their '
                             'directory names)')
    parser.add_argument('-v', '--verbose', action='store_true',
                        help='print the read speed and the topics read')
    parser.add_argument('-q', '--quiet', action='store_true',
                        help='print no table (errors and warnings still go to stderr)')
    args = parser.parse_args(argv)
    if args.labels is not None:
        args.labels = [label.strip() for label in args.labels.split(',')]
        if len(args.labels) != len(args.bags) or len(set(args.labels)) != len(args.labels):
            parser.error(f'--labels needs {len(args.bags)} different names, one per BAG')
    return args


def load_settings(args):
    """(AxisParameters, steady_state_after) from config/ plus --params-file."""
    values = load_parameters(NODE_NAME, default_files() + [Path(p) for p in args.params_file])
    params = AxisParameters.from_parameters(values)
    steady = args.steady_state_after
    if steady is None:
        steady = float(values.get('steady_state_after', metrics.STEADY_STATE_AFTER))
    if not steady >= 0.0:
        raise ConfigError(f'steady_state_after = {steady!r}: must be >= 0 s')
    return params, steady


def bag_name(path, taken):
    path = Path(path)
    name = path.stem if path.suffix == '.mcap' else path.name
    return str(path) if name in taken else name




def print_table(results, out=sys.stdout):
    names = list(results)
    rows = [(label, [show(results[n]['evaluation'].metrics) for n in names])
            for label, show in ROWS]
    rows.append(('truncated', ['yes' if results[n]['recording'].truncated else 'no'
                               for n in names]))
    width = max(len(label) for label, _ in rows)
    columns = [max(len(n), *(len(r[1][i]) for r in rows)) for i, n in enumerate(names)]
    print(' ' * width + '  ' + '  '.join(n.rjust(w) for n, w in zip(names, columns)), file=out)
    for label, cells in rows:
        print(label.ljust(width) + '  ' + '  '.join(c.rjust(w) for c, w in zip(cells, columns)),
              file=out)


def result_json(name, recording, evaluation):
    return {
        'name': name,
        'bag': str(recording.path),
        'metrics': evaluation.metrics.as_dict(),
        'truncated': recording.truncated,
        'problem': recording.problem,
        'warnings': recording.warnings,
        'topics': recording.topics,
        'message_counts': recording.message_counts,
        'non_finite': recording.non_finite,
        'duplicate_samples': evaluation.duplicate_samples,
        'read': {'messages': recording.messages_read, 'seconds': recording.read_seconds,
                 'messages_per_second': recording.messages_per_second},
    }


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        params, steady = load_settings(args)
    except ConfigError as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 2
    topics = Topics(state=args.state_topic, pressure_1=args.pressure_topics[0],
                    pressure_2=args.pressure_topics[1], command=args.command_topic,
                    reference=args.reference_topic)
    results, failed = {}, False
    for k, path in enumerate(args.bags):
        try:
            recording = bag_reader.read_bag(path, topics, args.namespace)
        except BagError as exc:
            print(f'analyze: {exc}', file=sys.stderr)
            failed = True
            continue
        name = args.labels[k] if args.labels else bag_name(path, results)
        if recording.truncated:
            print(f'analyze: warning: {path} is truncated ({recording.problem}); the metrics '
                  'cover what it holds', file=sys.stderr)
        for warning in recording.warnings:
            print(f'analyze: warning: {path}: {warning}', file=sys.stderr)
        evaluation = trial.evaluate(recording.trial, params.conductance_max, params.voltage_max,
                                    steady)
        results[name] = {'recording': recording, 'evaluation': evaluation}
        if args.verbose:
            print(f'{path}: {recording.messages_read} messages of '
                  f'{", ".join(recording.topics.values())} read in '
                  f'{recording.read_seconds:.3f} s ({recording.messages_per_second:,.0f} msg/s)')
    if results and not args.quiet:
        print_table(results)
    try:
        if args.plots and results:
            from . import plots
            root = Path(args.plots)
            for name, result in results.items():
                plots.trial_figures(result['evaluation'], params, root / name, name)
            if len(results) > 1:
                plots.overlay_figures({n: r['evaluation'] for n, r in results.items()}, root)
            if not args.quiet:
                print(f'figures written under {root}')
        if args.json:
            document = [result_json(n, r['recording'], r['evaluation'])
                        for n, r in results.items()]
            Path(args.json).write_text(json.dumps(finite(document), indent=2) + '\n')
    except OSError as exc:
        print(f'analyze: cannot write {exc.filename}: {exc.strerror}', file=sys.stderr)
        return 1
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
