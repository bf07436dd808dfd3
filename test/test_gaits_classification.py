"""Classification (paper §8): height-function volumes (checked by Stokes), rho, families."""
import numpy as np
import pytest

from snakeboard_gaits.gaits.base import SinusoidGait
from snakeboard_gaits.gaits.classification import classify, connection_line_integral, height_volumes
from snakeboard_gaits.gaits.expression import ExpressionGait
from snakeboard_gaits.gaits.families import ZeroAreaGait, rectangle
from snakeboard_gaits.mechanics import make_model


@pytest.fixture(scope='module')
def vis():
    return make_model('vis', m=1.0, j=1.0, R=1.0, H=1.0)


@pytest.fixture(scope='module')
def os_model():
    return make_model('os', M=1.0, H=1.0, Jr=0.1, Jw=0.01)


LOOPS = {
    'ellipse': SinusoidGait([[0.5], [0.0]], [[0.0], [0.4]], offset=(0.1, -0.2)),
    'figure_eight': SinusoidGait([[0.0, 0.4], [0.5, 0.0]], offset=(0.2, 0.1)),
    'rectangle': rectangle((0.1, 0.2), (0.4, 0.3), blend=0.5),
    'lissajous_3_2': ExpressionGait('0.5*sin(3*t)', '0.6*cos(2*t) + 0.1'),
}


@pytest.mark.parametrize('name', LOOPS)
@pytest.mark.parametrize('system', ['vis', 'os'])
def test_stokes_volume_under_height_functions_equals_connection_loop_integral(name, system, vis, os_model):
    model = vis if system == 'vis' else os_model
    volumes = height_volumes(model, LOOPS[name])
    line, scale = connection_line_integral(model, LOOPS[name])
    np.testing.assert_allclose(volumes, line, atol=1e-5 * scale.max())


def test_os_height_volume_closed_form(os_model):
    # F1 = (Jr / (M H)) cos 2 phi1 over the rectangle |phi1| <= a, |phi2| <= b, counter-clockwise
    a, b, jr = 0.5, 0.7, 0.1
    volumes = height_volumes(os_model, rectangle((0.0, 0.0), (a, b)))
    np.testing.assert_allclose(volumes, [jr * np.sin(2 * a) * 2 * b, 0.0, 0.0], atol=1e-7)


def test_families(vis, os_model):
    zero_area = ZeroAreaGait([0.8], [0.0, 0.3, 0.4])               # Prop. 2
    assert classify(vis, zero_area).family == 'PD'
    loop = SinusoidGait([[0.5], [0.0]], [[0.0], [0.4]])
    result = classify(vis, loop)
    assert result.family == 'KD' and abs(result.volumes[0]) > 0.01 and result.rho_max > 0.01
    # OS: moving one joint at a time keeps rho = 0 exactly (rho_dot = Jr cos phi1 phi1' phi2')
    pk = classify(os_model, rectangle((0.0, 0.0), (0.4, 0.6)))
    assert pk.family == 'PK' and pk.rho_max < 1e-12 and pk.volumes[0] > 0.01
    assert classify(os_model, rectangle((0.0, 0.0), (0.4, 0.6), blend=0.8)).family == 'KD'
