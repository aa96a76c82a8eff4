"""plant_node decides the middleware's publication mode before rclpy starts (issue 12,
item 4): asynchronous in realtime, the synchronous default in lockstep, from clock_mode as
the node will see it, whether it comes from config/, ``-p`` or a ``--params-file``."""
import os

import pytest

from pneumatic_common.realtime import PUBLICATION_MODE_VARIABLE
from pneumatic_plant import plant_node


@pytest.fixture
def publication_mode(monkeypatch):
    """The mode plant_node chooses for ``argv`` (None: the middleware's default)."""
    def choose(argv):
        monkeypatch.delenv(PUBLICATION_MODE_VARIABLE, raising=False)
        plant_node.choose_publication_mode(argv)
        return os.environ.get(PUBLICATION_MODE_VARIABLE)
    return choose


def params_file(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_config_realtime_publishes_asynchronously(publication_mode):
    assert plant_node.configured_clock_mode([]) == 'realtime'      # config/nodes.yaml
    assert publication_mode(['plant_node']) == 'ASYNCHRONOUS'


def test_lockstep_from_the_command_line_keeps_the_synchronous_default(publication_mode):
    assert publication_mode(['plant_node', '--ros-args', '-p', 'clock_mode:=lockstep']) is None


@pytest.mark.parametrize('section', ['plant_node', '/plant_node', '/**'])
def test_lockstep_from_a_params_file_keeps_the_synchronous_default(tmp_path, publication_mode,
                                                                   section):
    path = params_file(tmp_path, f'{section}:\n  ros__parameters:\n    clock_mode: lockstep\n')
    argv = ['plant_node', '--ros-args', '--params-file', path]
    assert plant_node.configured_clock_mode(argv) == 'lockstep'
    assert publication_mode(argv) is None


def test_overrides_apply_as_rclpy_applies_them(tmp_path):
    """The orders below are what rclpy 7.1.6 gives a node named plant_node (checked against
    Node._parameter_overrides): sections (every node's, the node's own) apply in the order
    they first appear; within one, the later value wins."""
    own = params_file(tmp_path, 'plant_node:\n  ros__parameters:\n    clock_mode: lockstep\n')
    every = params_file(tmp_path, '/**:\n  ros__parameters:\n    clock_mode: lockstep\n',
                        'all.yaml')
    mode = plant_node.configured_clock_mode
    assert mode(['x', '--ros-args', '-p', 'clock_mode:=realtime', '--params-file', own]) \
        == 'lockstep'
    assert mode(['x', '--ros-args', '--params-file', own, '-p', 'clock_mode:=realtime']) \
        == 'realtime'
    assert mode(['x', '--ros-args', '-p', 'clock_mode:=realtime', '--params-file', own,
                 '-p', 'clock_mode:=realtime']) == 'lockstep'
    assert mode(['x', '--ros-args', '--params-file', every, '-p', 'clock_mode:=realtime']) \
        == 'realtime'
    assert mode(['x', '--ros-args', '-p', 'clock_mode:=realtime', '--params-file', every]) \
        == 'lockstep'
    assert mode(['x', '--ros-args', '-p', 'plant_node:clock_mode:=realtime',
                 '-p', 'clock_mode:=lockstep']) == 'lockstep'
    # Another node's section and arguments after the ROS section do not count.
    other = params_file(tmp_path, 'fl_node:\n  ros__parameters:\n    clock_mode: lockstep\n',
                        'other.yaml')
    assert mode(['x', '--ros-args', '--params-file', other]) == 'realtime'
    assert mode(['x', '--ros-args', '-p', 'fl_node:clock_mode:=lockstep']) == 'realtime'
    assert mode(['x', '--ros-args', '--', '-p', 'clock_mode:=lockstep']) == 'realtime'
