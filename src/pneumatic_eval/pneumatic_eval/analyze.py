"""analyze: the metrics of recorded trials, side by side, and the paper's figures.

    ros2 run pneumatic_eval analyze BAG [BAG ...] [--plots DIR] [--json FILE] [-v]
        [--labels A,B,...] [--namespace NS] [--state-topic T] [--params-file F] [-q]

Each BAG is a bag directory (or its .mcap file) recorded by ``evaluator_node`` or by
``ros2 bag record`` of the contract topics. The index is computed by the same function the
evaluator node uses online (:func:`pneumatic_eval.trial.evaluate`), with the valve (C_max,
voltage_max) and steady_state_after the bag was recorded with, from its own metadata
(:mod:`pneumatic_eval.bag_metadata`): a ``--params-file`` that disagrees gets a warning
naming both values, and the bag's are used (``--steady-state-after`` does override the
bag's). A bag without them (recorded before bags carried them, or by ``ros2 bag record``)
is evaluated with config/axis.yaml (and ``--params-file``), with a note saying so. The rows
are :data:`pneumatic_eval.metrics.METRICS`; a figure that cannot be computed is ``n/a [k]``,
note k under the table giving the reason. A bag that cannot be read gets a one-line
message on stderr; the exit code is then 1 (2 for bad options or parameters).
"""
import argparse
import json
import sys
from pathlib import Path

from pneumatic_common import contract
from pneumatic_common.params import ConfigError, default_files, load_parameters
from pneumatic_plant.model import AxisParameters, Valve

from . import bag_metadata, bag_reader, metrics, trial
from .bag_reader import BagError, Topics
from .json_finite import finite

NODE_NAME = 'evaluator_node'

#: What the bag's recorded parameters are checked against: parameter -> AxisParameters field.
VALVE_FIELDS = {'valve.conductance_max': 'conductance_max', 'valve.voltage_max': 'voltage_max'}


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='analyze', description='Metrics (I(e,u), tracking errors) and figures of '
                                    'recorded trials.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--plots', metavar='DIR', help='write the figures (PNG) under DIR')
    parser.add_argument('--json', metavar='FILE', help='write the results as JSON')
    parser.add_argument('--namespace', help="the axis' namespace (default: found in the bag)")
    parser.add_argument('--state-topic', default=contract.STATE_TOPIC)
    parser.add_argument('--pressure-topics', nargs=2, default=list(contract.PRESSURE_TOPICS),
                        metavar=('CHAMBER_1', 'CHAMBER_2'))
    parser.add_argument('--command-topic', default=contract.COMMAND_TOPIC)
    parser.add_argument('--reference-topic', default=contract.REFERENCE_TOPIC)
    parser.add_argument('--params-file', action='append', default=[], metavar='FILE',
                        help='parameter file read after config/ (repeatable)')
    parser.add_argument('--steady-state-after', type=float, metavar='S',
                        help=f's after which max |e| is steady (default: the bag\'s, else '
                             f'the evaluator_node parameter, {metrics.STEADY_STATE_AFTER:g})')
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
    """(AxisParameters, steady_state_after, given) from config/ plus --params-file;
    ``given``: parameter of bag_metadata.RECORDED -> (value, the option that set it) for
    those a --params-file or --steady-state-after sets."""
    files = [Path(p) for p in args.params_file]
    values = load_parameters(NODE_NAME, default_files() + files)
    params = AxisParameters.from_parameters(values)
    steady = args.steady_state_after
    if steady is None:
        steady = float(values.get('steady_state_after', metrics.STEADY_STATE_AFTER))
    if not steady >= 0.0:
        raise ConfigError(f'steady_state_after = {steady!r}: must be >= 0 s')
    given = {}
    for path in files:
        for name, value in load_parameters(NODE_NAME, [path]).items():
            if name in bag_metadata.RECORDED:
                given[name] = (float(value), f'--params-file {path}')
    if args.steady_state_after is not None:
        given['steady_state_after'] = (steady, '--steady-state-after')
    return params, steady, given


def recording_settings(path, recording, params, steady, given):
    """(Valve, steady_state_after, {parameter: (value, source)}, messages) to evaluate the
    bag with: the bag's recorded parameters where it has them (--steady-state-after
    excepted), else the configuration's. ``messages``: a warning per --params-file value
    that disagrees with the bag's, and one note naming what the bag lacks.

    :raises bag_metadata.MetadataError: the bag records a value that is not valid.
    """
    recorded = bag_metadata.recorded_parameters(path, recording.files)
    configured = {name: getattr(params, field) for name, field in VALVE_FIELDS.items()}
    configured['steady_state_after'] = steady
    chosen, messages, lacking = {}, [], []
    for name in bag_metadata.RECORDED:
        value, source = given.get(name, (configured[name], 'config/'))
        if name in recorded and source != '--steady-state-after':
            if name in given and value != recorded[name]:
                messages.append(f'warning: {path}: {name} = {recorded[name]!r} in the bag, '
                                f'{value!r} in {source}: using the bag\'s, which its '
                                'figures were recorded with')
            value, source = recorded[name], 'bag'
        elif name not in recorded and source != '--steady-state-after':
            lacking.append(f'{name} = {value!r}')
        chosen[name] = (value, source)
    if lacking:
        messages.append(f'note: {path}: the bag does not record {", ".join(lacking)} '
                        '(an older evaluator or another recorder): using the configuration\'s')
    valve = Valve(voltage_max=chosen['valve.voltage_max'][0],
                  conductance_max=chosen['valve.conductance_max'][0])
    return valve, chosen['steady_state_after'][0], chosen, messages


def bag_name(path, taken):
    path = Path(path)
    name = path.stem if path.suffix == '.mcap' else path.name
    return str(path) if name in taken else name




def print_table(results, out=sys.stdout):
    """One column per bag, one row per metric (metrics.METRICS); n/a [k] with notes."""
    names = list(results)
    notes = {}

    def cell(name, metric):
        values = results[name]['evaluation'].metrics.as_dict()
        shown = metric.show(values[metric.name])
        if shown is not None:
            return shown
        if not metric.needs:
            return str(values[metric.name])
        reason = metrics.unavailable(values).get(metric.name, 'not computed')
        return f'n/a [{notes.setdefault((name, reason), len(notes) + 1)}]'

    rows = [(metric.row_label, [cell(n, metric) for n in names]) for metric in metrics.METRICS]
    rows.append(('truncated', ['yes' if results[n]['recording'].truncated else 'no'
                               for n in names]))
    width = max(len(label) for label, _ in rows)
    columns = [max(len(n), *(len(r[1][i]) for r in rows)) for i, n in enumerate(names)]
    print(' ' * width + '  ' + '  '.join(n.rjust(w) for n, w in zip(names, columns)), file=out)
    for label, cells in rows:
        print(label.ljust(width) + '  ' + '  '.join(c.rjust(w) for c, w in zip(cells, columns)),
              file=out)
    for (name, reason), k in notes.items():
        print(f'[{k}] {name}: n/a: {reason}', file=out)


def result_json(name, recording, evaluation, parameters):
    values = evaluation.metrics.as_dict()
    return {
        'name': name,
        'bag': str(recording.path),
        'metrics': values,
        'unavailable': metrics.unavailable(values),
        'parameters': {n: value for n, (value, _) in parameters.items()},
        'parameters_from': {n: source for n, (_, source) in parameters.items()},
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
        params, steady, given = load_settings(args)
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
        try:
            valve, bag_steady, parameters, messages = recording_settings(
                path, recording, params, steady, given)
        except bag_metadata.MetadataError as exc:
            print(f'analyze: {exc}', file=sys.stderr)
            failed = True
            continue
        for message in messages:
            print(f'analyze: {message}', file=sys.stderr)
        evaluation = trial.evaluate(recording.trial, valve, bag_steady)
        results[name] = {'recording': recording, 'evaluation': evaluation, 'valve': valve,
                         'parameters': parameters}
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
                plots.trial_figures(result['evaluation'], params, root / name, name,
                                    valve=result['valve'])
            if len(results) > 1:
                plots.overlay_figures({n: r['evaluation'] for n, r in results.items()}, root)
            if not args.quiet:
                print(f'figures written under {root}')
        if args.json:
            document = [result_json(n, r['recording'], r['evaluation'], r['parameters'])
                        for n, r in results.items()]
            Path(args.json).write_text(json.dumps(finite(document), indent=2) + '\n')
    except OSError as exc:
        print(f'analyze: cannot write {exc.filename}: {exc.strerror}', file=sys.stderr)
        return 1
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
