"""Each package's package.xml against what its code imports (no ROS needed: the sources are
parsed, not run).

For every package under src/: each module imported anywhere in its code (ast, top-level
name, the standard library left out) maps to a package.xml key: a ROS package by its own
name (rclpy, sensor_msgs, ...), a Python library by its ROS key (PYTHON_KEYS), our packages
by name. Production code (src/<pkg>/<pkg>/) must declare it in <exec_depend> (or <depend>),
test code (src/<pkg>/test/) in <test_depend> or <exec_depend>. And the packages are layered:
pneumatic_common < pneumatic_plant < pneumatic_controllers < pneumatic_eval, no package
importing one above it, in its code or its tests.
"""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'
#: The layering, lowest first: a package may import only those before it.
LAYERS = ('pneumatic_common', 'pneumatic_plant', 'pneumatic_controllers', 'pneumatic_eval')
#: Python libraries by their ROS (rosdep) key; a module not listed here (and not in the
#: standard library) is taken to be a ROS package of its own name.
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'zstandard': 'python3-zstandard',
    'matplotlib': 'python3-matplotlib',
    'pytest': 'python3-pytest',
    'mcap': 'python3-mcap',
    'rosbags': 'python3-rosbags',
    'lz4': 'python3-lz4',
    'setuptools': 'python3-setuptools',
    'numba': 'python3-numba',
    'dask': 'python3-dask',
    'distributed': 'python3-distributed',
    'pyarrow': 'python3-pyarrow',
    'tqdm': 'python3-tqdm',
}
#: Imports a package may make without declaring them, each guarded by an ImportError or
#: needed only for rare input, with the reason.
OPTIONAL = {
    'lz4': 'mcap_reading decompresses lz4 chunks of bags written by other recorders (ours '
           'write zstd); lz4 is not installed by the set-up',
}


def packages():
    """{name: directory} of the packages under src/."""
    found = {}
    for xml in sorted(SRC.glob('*/package.xml')):
        found[ET.parse(xml).getroot().findtext('name').strip()] = xml.parent
    return found


def declared(directory: Path) -> dict:
    """{'exec': keys, 'test': keys} declared in ``directory``/package.xml."""
    root = ET.parse(directory / 'package.xml').getroot()

    def keys(*tags):
        return {e.text.strip() for tag in tags for e in root.findall(tag) if e.text}
    return {'exec': keys('exec_depend', 'depend'), 'test': keys('test_depend', 'depend')}


def helper_modules() -> dict:
    """{module name: package} of the helper modules beside the packages' tests (a test may
    import one of another package's, e.g. ros_messages, through pytest.ini's pythonpath)."""
    return {path.stem: name for name, directory in packages().items()
            for path in (directory / 'test').glob('*.py')}


def imported(path: Path) -> set:
    """Top-level names of the absolute imports anywhere in the module at ``path``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split('.')[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def requirements(files, own: str, helpers: dict, base: Path) -> dict:
    """{package.xml key: first file importing it (relative to ``base``)} of ``files`` of
    package ``own``."""
    needed = {}
    for path in files:
        for name in sorted(imported(path)):
            if name in sys.stdlib_module_names or name == own or name in OPTIONAL:
                continue
            key = helpers.get(name) or PYTHON_KEYS.get(name, name)
            if key != own:
                needed.setdefault(key, path.relative_to(base).as_posix())
    return needed


def sources(directory: Path, part: str) -> list:
    """The .py files of a package's code (``part`` = its module directory) or its tests."""
    return sorted(p for p in (directory / part).rglob('*.py') if '__pycache__' not in p.parts)


def problems(name: str, directory: Path) -> list:
    """What is wrong with package ``name`` at ``directory``: undeclared dependencies and
    imports of a package above it, one line each."""
    declared_keys = declared(directory)
    helpers = helper_modules()
    base = directory.parent.parent
    code = requirements(sources(directory, name), name, {}, base)
    tests = requirements(sources(directory, 'test'), name, helpers, base)
    found = [f'{name}: {path} imports {key}, not an <exec_depend> in package.xml'
             for key, path in sorted(code.items()) if key not in declared_keys['exec']]
    found += [f'{name}: {path} imports {key}, neither a <test_depend> nor an <exec_depend>'
              for key, path in sorted(tests.items())
              if key not in declared_keys['test'] | declared_keys['exec']]
    above = LAYERS[LAYERS.index(name) + 1:] if name in LAYERS else ()
    found += [f'{name}: {path} imports {key}, a package above it ({" < ".join(LAYERS)})'
              for key, path in sorted({**tests, **code}.items()) if key in above]
    return found


def test_every_package_is_in_the_layering():
    assert sorted(packages()) == sorted(LAYERS)


@pytest.mark.parametrize('name', LAYERS)
def test_package_xml_declares_every_import_and_no_package_imports_one_above_it(name):
    assert problems(name, packages()[name]) == []


def test_an_undeclared_import_and_an_import_from_above_are_found(tmp_path):
    package = tmp_path / 'pneumatic_plant'
    (package / 'pneumatic_plant').mkdir(parents=True)
    (package / 'test').mkdir()
    (package / 'package.xml').write_text(
        '<package format="3"><name>pneumatic_plant</name>'
        '<exec_depend>rclpy</exec_depend><test_depend>python3-pytest</test_depend></package>')
    (package / 'pneumatic_plant' / 'node.py').write_text(
        'import json\nimport rclpy\nimport numpy as np\nfrom . import model\n'
        'def f():\n    from pneumatic_eval import trial\n')
    (package / 'test' / 'test_node.py').write_text('import pytest\nimport scipy.integrate\n')
    found = problems('pneumatic_plant', package)
    assert any('imports python3-numpy, not an <exec_depend>' in line for line in found)
    assert any('imports python3-scipy, neither a <test_depend>' in line for line in found)
    assert any('imports pneumatic_eval, a package above it' in line for line in found)
    assert not any('json' in line or 'rclpy' in line or 'pytest' in line for line in found)
