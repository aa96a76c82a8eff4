"""tools/build_inputs_changed.py, the staleness check of tools/setup.sh, on a temporary tree.

Python writes ``__pycache__`` beside the symlinked sources whenever a node runs with
bytecode writing on; the former ``find src config -newer stamp`` check took that for a
change and every `make` after running a node ran colcon build (issue 10).
"""
import os
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tools'))
from build_inputs_changed import check  # noqa: E402


def make_workspace(root):
    """A workspace of one package, built: build/ and install/ exist and the stamp is written."""
    pkg = root / 'src' / 'pkg'
    for path, text in {
        'src/pkg/package.xml': '<package><name>pkg</name></package>\n',
        'src/pkg/setup.py': 'from setuptools import setup\nsetup(name="pkg")\n',
        'src/pkg/setup.cfg': '[develop]\nscript_dir=$base/lib/pkg\n',
        'src/pkg/resource/pkg': '',
        'src/pkg/pkg/__init__.py': '',
        'src/pkg/pkg/node.py': 'def main():\n    pass\n',
        'src/pkg/test/test_node.py': 'def test_x():\n    pass\n',
        'config/axis.yaml': 'a: 1\n',
        'colcon.meta': '{"names": {}}\n',
        'venv_record': 'abc\n',
    }.items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text(text)
    (pkg / 'config').symlink_to('../../config')
    for base in ('build', 'install'):
        (root / base / 'pkg').mkdir(parents=True)
    assert run(root).startswith('changed: no record')
    commit(root)
    assert run(root) == 'unchanged'
    return root


def run(root):
    return check(root, root / 'stamp', root / 'stamp.pending', (root / 'venv_record',))


def commit(root):
    """What setup.sh does after a successful build."""
    os.replace(root / 'stamp.pending', root / 'stamp')


def touch_later(path):
    """Give ``path`` a modification time after the stamp's (what -newer compared)."""
    later = time.time() + 10
    os.utime(path, (later, later))


def write_bytecode(root):
    for where in ('src/pkg/pkg', 'src/pkg/test'):
        cache = root / where / '__pycache__'
        cache.mkdir()
        (cache / 'node.cpython-311.pyc').write_bytes(b'\x00' * 16)
    (root / 'src/pkg/pkg/stale.pyc').write_bytes(b'\x00')
    (root / 'src/pkg/.pytest_cache').mkdir()
    (root / 'src/pkg/pkg/.node.py.swp').write_bytes(b'x')
    touch_later(root / 'src/pkg/pkg')


def edit_module(root):
    (root / 'src/pkg/pkg/node.py').write_text('def main():\n    return 1\n')
    touch_later(root / 'src/pkg/pkg/node.py')


def edit_config(root):
    (root / 'config/axis.yaml').write_text('a: 2\n')


def touch_setup(root):
    touch_later(root / 'src/pkg/setup.py')


@pytest.mark.parametrize('change', [write_bytecode, edit_module, edit_config, touch_setup])
def test_what_the_symlinked_install_sees_without_a_build_is_no_change(tmp_path, change):
    root = make_workspace(tmp_path)
    change(root)
    assert run(root) == 'unchanged'


@pytest.mark.parametrize('change, reason', [
    (lambda r: (r / 'src/pkg/setup.py').write_text('setup(name="pkg", entry_points={})\n'),
     'src/pkg/setup.py changed'),
    (lambda r: (r / 'src/pkg/setup.cfg').write_text('[develop]\n'), 'src/pkg/setup.cfg changed'),
    (lambda r: (r / 'src/pkg/package.xml').write_text(
        '<package><name>pkg</name><depend>x</depend></package>\n'),
     'src/pkg/package.xml changed'),
    (lambda r: (r / 'src/pkg/resource/pkg').write_text('marker\n'),
     'src/pkg/resource/pkg changed'),
    (lambda r: (r / 'src/pkg/pkg/estop.py').write_text(''), 'src/pkg/pkg/estop.py added'),
    (lambda r: (r / 'src/pkg/pkg/node.py').unlink(), 'src/pkg/pkg/node.py removed'),
    (lambda r: (r / 'config/extra.yaml').write_text(''), 'config/extra.yaml added'),
    (lambda r: (r / 'colcon.meta').write_text('{}\n'), 'colcon.meta changed'),
    (lambda r: (r / 'venv_record').write_text('def\n'), 'venv_record changed'),
    (lambda r: (r / 'install/pkg').rmdir(), 'install/pkg is missing'),
])
def test_a_change_colcon_must_see_asks_for_a_build_until_one_succeeds(tmp_path, change, reason):
    root = make_workspace(tmp_path)
    change(root)
    first = run(root)
    assert first.startswith('changed: ') and reason in first, first
    assert run(root) == first                 # the build failed: still to do
    if 'missing' not in reason:
        commit(root)
        assert run(root) == 'unchanged'


def test_a_damaged_stamp_asks_for_a_build(tmp_path):
    root = make_workspace(tmp_path)
    (root / 'stamp').write_text('not json')
    assert run(root).startswith('changed: ')
    (root / 'stamp').write_text('[]')
    assert run(root).startswith('changed: ')
