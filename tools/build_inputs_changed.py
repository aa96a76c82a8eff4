#!/usr/bin/env python3
"""Whether the workspace needs `colcon build` again: its build inputs against the last build's.

tools/setup.sh builds with ``colcon build --symlink-install``: every package directory,
``package.xml``, ``setup.py``, ``setup.cfg``, ``resource/*`` and each installed config file
is a symlink into src/, so an edit of an existing module or config file is live without a
build. A build is needed when what colcon reads or installs changes:

* the content of a build-definition file (``package.xml``, ``setup.py``, ``setup.cfg``,
  ``pyproject.toml``, ``MANIFEST.in``, ``CMakeLists.txt``, ``colcon.pkg``, ``colcon.meta``,
  ``COLCON_IGNORE``/``AMENT_IGNORE``, anything under a package's ``resource/``), or of a
  file named with ``--also`` (the set-up's record of the Python environment);
* the set of files: a file or symlink added, removed or retargeted (a new module, a new
  config file, a new package);
* a package without its build/ or install/ directory.

Never inputs: what running the code writes beside the sources (``__pycache__``, ``*.pyc``,
``*.pyo``), ``*.egg-info`` and hidden files and directories (``.pytest_cache``, editor swap
files). Modification times are not used: they change when nothing that matters does.

Usage::

    build_inputs_changed.py --stamp FILE --pending FILE [--root DIR] [--also FILE ...]

prints ``unchanged``, or ``changed: <what>`` after writing the current inputs to the
``--pending`` file, which the caller moves onto ``--stamp`` once the build has succeeded.
Exit status 0 either way; any other status is an error (the caller then builds).
"""
import argparse
import hashlib
import json
import os
import re
import sys
from pathlib import Path

#: Where the inputs are, relative to the workspace root.
INPUT_TREES = ('src', 'config')
INPUT_FILES = ('colcon.meta',)
#: Files whose content colcon or setuptools reads.
BUILD_DEFINITION_NAMES = frozenset((
    'package.xml', 'setup.py', 'setup.cfg', 'pyproject.toml', 'MANIFEST.in',
    'CMakeLists.txt', 'colcon.pkg', 'colcon.meta', 'COLCON_IGNORE', 'AMENT_IGNORE'))
GENERATED_DIRS = frozenset(('__pycache__',))
GENERATED_SUFFIXES = ('.pyc', '.pyo', '.egg-info')


def _ignored(name: str) -> bool:
    return (name.startswith('.') or name.endswith('~') or name in GENERATED_DIRS
            or name.endswith(GENERATED_SUFFIXES))


def _digest(path: Path) -> str:
    return 'sha256:' + hashlib.sha256(path.read_bytes()).hexdigest()


def _entry(path: Path, rel: str) -> str:
    """What of ``path`` is a build input: a symlink's target, a build-definition file's
    content, or only that a plain file exists."""
    if path.is_symlink():
        return 'link:' + os.readlink(path)
    parts = rel.split('/')
    if parts[-1] in BUILD_DEFINITION_NAMES or 'resource' in parts[:-1]:
        return _digest(path)
    return 'file'


def build_inputs(root: Path, also: tuple = ()) -> dict:
    """{path relative to ``root``: entry} of every build input of the workspace at ``root``."""
    inputs = {}
    for tree in INPUT_TREES:
        for dirpath, dirnames, filenames in os.walk(root / tree):
            here = Path(dirpath)
            dirnames[:] = sorted(d for d in dirnames if not _ignored(d))
            # os.walk lists symlinks to directories among dirnames and does not enter them.
            for name in [d for d in dirnames if (here / d).is_symlink()] + filenames:
                if _ignored(name):
                    continue
                rel = (here / name).relative_to(root).as_posix()
                inputs[rel] = _entry(here / name, rel)
    for name in INPUT_FILES:
        if (root / name).exists():
            inputs[name] = _digest(root / name)
    for path in also:
        path = Path(path)
        inputs[f'also:{path}'] = _digest(path) if path.exists() else 'missing'
    return inputs


def missing_outputs(root: Path) -> list:
    """Packages under src/ (a package.xml) whose build/ or install/ directory is missing."""
    missing = []
    for package_xml in sorted((root / 'src').glob('*/package.xml')):
        if (package_xml.parent / 'COLCON_IGNORE').exists():
            continue
        name = re.search(r'<name>\s*([^<\s]+)\s*</name>', package_xml.read_text())
        package = name.group(1) if name else package_xml.parent.name
        missing += [f'{base}/{package}' for base in ('build', 'install')
                    if not (root / base / package).is_dir()]
    return missing


def differences(old: dict, new: dict) -> list:
    """Human-readable differences between two :func:`build_inputs` results."""
    out = [f'{path} added' for path in sorted(new.keys() - old.keys())]
    out += [f'{path} removed' for path in sorted(old.keys() - new.keys())]
    out += [f'{path} changed' for path in sorted(old.keys() & new.keys())
            if old[path] != new[path]]
    return out


def check(root: Path, stamp: Path, pending: Path, also: tuple = ()) -> str:
    """``'unchanged'``, or ``'changed: ...'`` after writing the inputs to ``pending``."""
    inputs = build_inputs(root, also)
    try:
        recorded = json.loads(stamp.read_text())
        reasons = differences(recorded, inputs) if isinstance(recorded, dict) else \
            [f'{stamp} is not a record of build inputs']
    except FileNotFoundError:
        reasons = ['no record of a previous build']
    except (OSError, ValueError) as exc:
        reasons = [f'{stamp} unreadable ({exc})']
    reasons += [f'{path} is missing' for path in missing_outputs(root)]
    if not reasons:
        return 'unchanged'
    pending.write_text(json.dumps(inputs, indent=0, sort_keys=True) + '\n')
    more = f' and {len(reasons) - 3} more' if len(reasons) > 3 else ''
    return 'changed: ' + ', '.join(reasons[:3]) + more


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--root', type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument('--stamp', type=Path, required=True)
    parser.add_argument('--pending', type=Path, required=True)
    parser.add_argument('--also', type=Path, action='append', default=[])
    args = parser.parse_args(argv)
    print(check(args.root, args.stamp, args.pending, tuple(args.also)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
