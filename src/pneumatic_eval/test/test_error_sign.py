"""One sign of the tracking error everywhere: the paper's e = y_d - y (issue 12 item 6).

The metrics (what a metric of :data:`pneumatic_eval.metrics.METRICS` is given), the laws'
``error`` term and the ROS-free closed loop all define e = y_d - y.
"""
import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_controllers import laws
from pneumatic_controllers.profiles import Hold
from pneumatic_eval import closed_loop, metrics
from pneumatic_plant.model import AxisParameters, Valve

Y = np.array([0.26, 0.25, 0.20])
Y_D = np.array([0.25, 0.25, 0.25])


def test_a_metric_sees_e_as_y_d_minus_y(monkeypatch):
    seen = []
    probe = metrics.Metric('probe', 'probe', 'm', 1.0, '.3g',
                           lambda samples: seen.append(samples.e.copy()) or 0.0)
    monkeypatch.setattr(metrics, 'METRICS', (probe,))
    metrics.trial_metrics(np.array([0, 1, 2]) * 1_000_000, Y, Y_D, np.zeros(3),
                          Valve(voltage_max=10.0, conductance_max=1e-7))
    np.testing.assert_array_equal(seen[0], Y_D - Y)


@pytest.mark.parametrize('name', ['pid', 'fl', 'smc'])
def test_each_law_reports_e_as_y_d_minus_y(name):
    law = laws.build(name, load_parameters(laws.section(name)))
    axis = AxisParameters.from_parameters(load_parameters('plant_node'))
    sample = (0.26, 0.0, *axis.initial_state()[2:])
    _, terms = law.update(sample, (0.25, 0.0, 0.0, 0.0), 0.0)
    assert terms['error'] == 0.25 - 0.26


def test_the_closed_loop_reports_e_as_y_d_minus_y():
    plant = AxisParameters.from_parameters(load_parameters('plant_node'))
    law = laws.build('pid', load_parameters(laws.section('pid')))
    result = closed_loop.run(law, Hold(0.3), plant, duration=0.01)
    np.testing.assert_array_equal(result.error, result.y_d - result.y)
    assert result.error[0] > 0.0     # starts below 0.3 m: e > 0
