"""The law registry (entry-point group pneumatic_controllers.laws) and the preview contract."""
import math
from importlib.metadata import EntryPoint

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers import feedback_linearization, laws, pid, sliding_mode
from pneumatic_controllers.controller import Controller, preview_grid

PAPER_LAWS = {'pid': pid, 'fl': feedback_linearization, 'smc': sliding_mode}


@pytest.fixture
def registry(monkeypatch):
    """registry(*entry points): the group holds these instead of what is installed."""
    def install(*points):
        monkeypatch.setattr(laws, 'entry_points', lambda group: [
            p for p in points if p.group == group])
        laws._registered.cache_clear()
    yield install
    laws._registered.cache_clear()


def test_the_three_paper_laws_are_registered_under_their_names():
    assert {'pid', 'fl', 'smc'} <= set(laws.names())
    for name, module in PAPER_LAWS.items():
        assert laws.load(name) is module.from_parameters
        assert laws.section(name) == laws.node_name(name) == f'{name}_node'


def test_a_law_built_from_the_registry_is_the_one_its_module_builds():
    values = load_parameters('smc_node')
    assert laws.build('smc', values).gains == sliding_mode.from_parameters(values).gains


def test_an_unknown_law_is_refused_naming_the_installed_ones():
    with pytest.raises(laws.UnknownLaw) as error:
        laws.load('lqr', parameter='law')
    message = str(error.value)
    assert message.startswith('parameter "law" = \'lqr\': no such law')
    assert 'installed laws: ' + ', '.join(laws.names()) in message
    assert laws.GROUP in message and '\n' not in message
    assert isinstance(error.value, ConfigError)      # a node stops with exit 2 on it


def test_a_name_two_distributions_register_is_refused_naming_both(registry):
    registry(EntryPoint('mpc', 'one_mpc:build', laws.GROUP),
             EntryPoint('mpc', 'other_mpc:build', laws.GROUP))
    with pytest.raises(ConfigError, match='registered more than once.*one_mpc:build.*'
                                          'other_mpc:build'):
        laws.load('mpc')


def test_a_law_that_cannot_be_imported_names_its_entry_point(registry):
    registry(EntryPoint('broken', 'no_such_module_here:build', laws.GROUP),
             EntryPoint('ignored', 'x:y', 'another.group'))
    assert laws.names() == ('broken',)
    with pytest.raises(ConfigError, match='no_such_module_here:build.*cannot be loaded: '
                                          'ModuleNotFoundError'):
        laws.load('broken')


def test_no_law_installed_says_none(registry):
    registry()
    with pytest.raises(laws.UnknownLaw, match='installed laws: none'):
        laws.load('pid')


def test_node_arguments_run_the_law_under_its_node_name():
    assert laws.node_arguments('smc') == ['-p', 'law:=smc', '-r', '__node:=smc_node']


class Ahead(Controller):
    """V = y_d(t + 2 ms) - y: a law with a preview of 3 points 1 ms apart."""

    TERM_NAMES = ('ahead',)
    PREVIEW = (3, 0.001)

    def _update(self, sample, reference, dt, preview):
        self.seen = preview
        return preview[2][0] - sample[0], {'ahead': preview[2][0], 'saturated': 0.0}


SAMPLE = (0.1, 0.0, 3e5, 3e5)
POINTS = ((0.2, 0.0, 0.0, 0.0), (0.3, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0))


def test_a_law_with_a_preview_gets_the_points_and_the_nan_guard_covers_them():
    law = Ahead()
    assert preview_grid(law) == (3, 1_000_000)
    voltage, terms = law.update(SAMPLE, POINTS[0], 0.001, POINTS)
    assert voltage == pytest.approx(0.4) and terms['invalid'] == 0.0 and law.seen == POINTS
    bad = (POINTS[0], (math.nan, 0.0, 0.0, 0.0), POINTS[2])
    voltage, terms = law.update(SAMPLE, POINTS[0], 0.001, bad)
    assert voltage == 0.0 and terms['invalid'] == 1.0
    voltage, terms = law.update(SAMPLE, POINTS[0], 0.001, (POINTS[0], (0.3, 0.0)))
    assert voltage == 0.0 and terms['invalid'] == 1.0


def test_the_paper_laws_have_no_preview_and_are_called_as_before():
    for name, module in PAPER_LAWS.items():
        law = module.from_parameters(load_parameters(f'{name}_node'))
        assert law.preview() is None and preview_grid(law) is None
        reference = (0.25, 0.0, 0.0, 0.0)
        assert law.update(SAMPLE, reference, 0.001) == \
            module.from_parameters(load_parameters(f'{name}_node')).update(
                SAMPLE, reference, 0.001, None)


@pytest.mark.parametrize('preview, words', [
    ((0, 0.001), 'points = 0'), ((2.0, 0.001), 'points = 2.0'),
    ((2, 0.0), 'spacing = 0.0'), ((2, math.nan), 'spacing = nan'), (3, 'not (points'),
])
def test_a_bad_preview_is_refused_naming_the_law(preview, words):
    law = Ahead()
    law.PREVIEW = preview
    with pytest.raises(ConfigError, match='law Ahead') as error:
        preview_grid(law)
    assert words in str(error.value)


def test_a_factory_that_returns_no_controller_is_refused():
    from pneumatic_controllers.controller_settings import ControllerSettings
    values = load_parameters('controller_node')
    with pytest.raises(ConfigError, match='returned a dict, not a pneumatic_controllers'):
        ControllerSettings.from_parameters(values, lambda values: {})
    settings = ControllerSettings.from_parameters(values, lambda values: Ahead())
    assert settings.preview == (3, 1_000_000)


def test_a_law_without_a_config_section_takes_it_from_a_params_file(tmp_path):
    from pneumatic_controllers.controller_settings import law_defaults
    mine = tmp_path / 'mine.yaml'
    mine.write_text('mpc_node:\n  ros__parameters:\n    horizon_points: 5\n'
                    'smc_node:\n  ros__parameters:\n    lamda: 120.0\n')
    argv = ['controller_node', '--ros-args', '--params-file', str(mine)]
    assert law_defaults('mpc', argv)['horizon_points'] == 5
    # A law config/ has a section for: config/ alone (a misspelt name stays unused and is
    # named in the node's warning).
    smc = law_defaults('smc', argv)
    assert 'lamda' not in smc and smc == load_parameters('smc_node')


def test_the_paper_laws_offer_their_kernel_and_a_plain_law_none():
    for name in PAPER_LAWS:
        law = laws.build(name, load_parameters(laws.section(name)))
        kernel = laws.fast_kernel(law)
        assert kernel.functions[0] is kernel.update
        # the kernel is what _update computes: the same numbers from the same inputs
        sample, reference = (0.24, 0.1, 3.6e5, 3.4e5), (0.25, 0.9, -5.0, -80.0)
        u, memory, terms = kernel.update(kernel.params, kernel.gains, kernel.memory, sample,
                                         reference, 0.0)
        voltage, named = law.update(sample, reference, 0.0)
        assert (u, terms) == (voltage, tuple(named[n] for n in law.term_names()[:-1]))
    assert laws.fast_kernel(Ahead()) is None


def test_a_fast_kernel_that_is_not_one_is_refused_naming_the_law():
    class Odd(Ahead):
        def fast_kernel(self):
            return (print, None, (), ())
    with pytest.raises(ConfigError, match='law Odd: fast_kernel\\(\\) returned tuple'):
        laws.fast_kernel(Odd())
