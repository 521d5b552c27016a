"""Ratio kinematics and the documented sign convention, and its refusals."""

from __future__ import annotations

import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.model.drivetrain import Transmission

RIG = dict(ratio_a=1.0, sprocket_ratios=(0.875, 1.0, 1.125), spring_ratio=1.0, wind_direction=-1,
           brake_gear=0, idle_gear=1, launch_gear=2)
# The paper's §3 convention with the Fig. 4 ratios: R_BL = 0.4 < R_A = 1 < R_BB = 2.
PAPER = dict(ratio_a=1.0, sprocket_ratios=(0.4, 1.0, 2.0), spring_ratio=1.0, wind_direction=1,
             brake_gear=2, idle_gear=1, launch_gear=0)


def test_rig_rates() -> None:
    """Rig: theta_D = (R_A - R_B) theta_w / 2 winds the strap, so +1/16 in 14T, -1/16 in 18T."""
    trans = Transmission(**RIG)  # type: ignore[arg-type]
    assert trans.spring_rate(0) == pytest.approx(1 / 16)
    assert trans.spring_rate(1) == 0.0
    assert trans.spring_rate(2) == pytest.approx(-1 / 16)


def test_paper_rates_follow_eq3() -> None:
    """Eq. (3): theta_s = theta_s0 - R_s (R_A - R_B) x / (2 r_w), so d theta_s / d theta_w =
    R_s (R_B - R_A) / 2: +0.5 in R_BB = 2, -0.3 in R_BL = 0.4."""
    trans = Transmission(**PAPER)  # type: ignore[arg-type]
    assert trans.spring_rate(2) == pytest.approx(0.5)
    assert trans.spring_rate(0) == pytest.approx(-0.3)


@pytest.mark.parametrize(('change', 'name'), [
    ({'sprocket_ratios': (0.875, 1.125)}, 'sprocket_ratios'),
    ({'sprocket_ratios': (0.875, -1.0, 1.125)}, 'sprocket_ratios'),
    ({'brake_gear': 2, 'launch_gear': 0}, 'brake_gear'),
    ({'launch_gear': 1}, 'launch_gear'),
    ({'idle_gear': 0}, 'idle_gear'),
    ({'idle_gear': 3}, 'idle_gear'),
    ({'wind_direction': 0}, 'wind_direction'),
    ({'wind_direction': 1}, 'brake_gear'),
    ({'ratio_a': float('nan')}, 'ratio_a'),
    ({'spring_ratio': 0.0}, 'spring_ratio'),
])
def test_refusals_name_the_parameter(change: dict[str, object], name: str) -> None:
    args = dict(RIG)
    args.update(change)
    with pytest.raises(ConfigError) as err:
        Transmission(**args)  # type: ignore[arg-type]
    assert err.value.name == name
    assert str(err.value).startswith(f'{name}: ')
