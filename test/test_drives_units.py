"""Joint <-> motor conversions against closed forms."""
import math

import pytest

from snakeboard_gaits.drives.units import Transmission


def test_closed_form_with_reversed_direction_and_offset():
    t = Transmission(belt_ratio=3.0, units_per_rev=4096, direction=-1, zero_offset_rev=0.25,
                     torque_constant=0.05)
    # -1 * 3 * 4096 counts/rev * (pi/2) / (2 pi) + 0.25 rev * 4096 = -3072 + 1024
    assert t.to_motor(math.pi / 2) == pytest.approx(-2048.0)
    assert t.to_joint(-2048.0) == pytest.approx(math.pi / 2)
    assert t.velocity_to_motor(2 * math.pi) == pytest.approx(-3 * 4096)
    assert t.velocity_to_joint(-3 * 4096) == pytest.approx(2 * math.pi)
    assert t.effort(2.0) == pytest.approx(-0.3)


def test_round_trip_and_zeroing():
    t = Transmission(belt_ratio=2.5, units_per_rev=1.0, direction=1)
    for angle in (-2.4, -0.1, 0.0, 1.3):
        assert t.to_joint(t.to_motor(angle)) == pytest.approx(angle)
    zeroed = t.zeroed_at(7.5)
    assert zeroed.zero_offset_rev == 7.5
    assert zeroed.to_joint(7.5) == 0.0
    assert zeroed.to_motor(2 * math.pi) == pytest.approx(7.5 + 2.5)


@pytest.mark.parametrize('kwargs', [dict(belt_ratio=0.0, units_per_rev=1), dict(belt_ratio=1, units_per_rev=-1),
                                    dict(belt_ratio=1, units_per_rev=1, direction=0),
                                    dict(belt_ratio=math.nan, units_per_rev=1)])
def test_bad_transmissions_are_refused(kwargs):
    with pytest.raises(ValueError):
        Transmission(**kwargs)
    with pytest.raises(ValueError):
        Transmission(1.0, 1.0).zeroed_at(math.inf)
