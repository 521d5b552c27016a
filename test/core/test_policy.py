"""The RB / idle / LA policy: modes, interlocks, limits, dwell and hysteresis."""

from __future__ import annotations

import math

import pytest

from rbla_ros.control.policy import ModePolicy, PolicyConfig, PolicyInput, Reason
from rbla_ros.errors import ConfigError
from rbla_ros.model.drivetrain import Mode

MS = 1_000_000
CFG = PolicyConfig(spring_angle_max_rad=4.8, charge_lookahead_rad=0.25,
                   discharge_lookahead_rad=0.2, min_dwell_s=0.1, stale_timeout_s=0.015)


def inp(t_ms: float, demand: float, theta: float, *, speed: float = 10.0,
        sample_ms: float | None = None, valid: bool = True) -> PolicyInput:
    sample = t_ms if sample_ms is None else sample_ms
    return PolicyInput(now_ns=int(t_ms * MS), demand=demand, spring_angle_rad=theta,
                       axle_speed_rad_s=speed, sample_time_ns=int(sample * MS),
                       sample_valid=valid)


@pytest.mark.parametrize(('demand', 'theta', 'mode'), [
    (-2.0, 1.0, Mode.BRAKE),
    (2.0, 1.0, Mode.LAUNCH),
    (0.0, 1.0, Mode.IDLE),
    (-0.3, 1.0, Mode.IDLE),       # inside the dead band
    (-2.0, 4.6, Mode.IDLE),       # at/above full threshold 4.8 - 0.25 = 4.55
    (2.0, 0.1, Mode.IDLE),        # empty: below 0 + 0.2
])
def test_mode_from_demand_and_spring(demand: float, theta: float, mode: Mode) -> None:
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, theta))
    assert policy.decide(inp(200, demand, theta)).mode is mode


def test_no_brake_when_axle_is_stopped() -> None:
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, 1.0))
    assert policy.decide(inp(200, -2.0, 1.0, speed=0.0)).mode is Mode.IDLE


def test_brake_stops_at_full_with_lookahead_and_refills_after_hysteresis() -> None:
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, 4.0))
    assert policy.decide(inp(200, -2.0, 4.0)).mode is Mode.BRAKE
    d = policy.decide(inp(201, -2.0, 4.55))
    assert (d.mode, d.reason, d.changed) == (Mode.IDLE, Reason.FULL, True)
    # Safety idle ignores dwell; charging again needs theta < 4.55 - 0.2.
    assert policy.decide(inp(500, -2.0, 4.40)).mode is Mode.IDLE
    assert policy.decide(inp(600, -2.0, 4.34)).mode is Mode.BRAKE


def test_launch_stops_at_empty() -> None:
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, 3.0))
    assert policy.decide(inp(200, 2.0, 3.0)).mode is Mode.LAUNCH
    d = policy.decide(inp(201, 2.0, 0.2))
    assert (d.mode, d.reason) == (Mode.IDLE, Reason.EMPTY)


@pytest.mark.parametrize(('kwargs', 'reason'), [
    ({'sample_ms': 185.0}, Reason.STALE),            # 15 ms old
    ({'valid': False}, Reason.NON_FINITE),
    ({'speed': math.nan}, Reason.NON_FINITE),
])
def test_interlocks_idle_at_once(kwargs: dict[str, object], reason: Reason) -> None:
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, 2.0))
    assert policy.decide(inp(150, -2.0, 2.0)).mode is Mode.BRAKE
    d = policy.decide(inp(200, -2.0, 2.0, **kwargs))  # type: ignore[arg-type]
    assert (d.mode, d.reason, d.changed) == (Mode.IDLE, reason, True)


def test_no_data_and_non_finite_demand() -> None:
    policy = ModePolicy(CFG)
    none = PolicyInput(now_ns=0, demand=-2.0, spring_angle_rad=1.0, axle_speed_rad_s=1.0,
                       sample_time_ns=None)
    assert policy.decide(none).reason is Reason.NO_DATA
    assert policy.decide(inp(200, math.nan, 1.0)).reason is Reason.NON_FINITE


def test_stale_just_below_timeout_is_not_stale() -> None:
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, 2.0))
    assert policy.decide(inp(200, -2.0, 2.0, sample_ms=185.001)).mode is Mode.BRAKE


def test_dwell_and_hysteresis_prevent_chatter() -> None:
    """Demand dithering around the 0.5 threshold at 1 kHz for 1 s: a handful of changes at most.

    Exit needs |demand| < 0.2 (hysteresis) and every demand-driven change waits 100 ms (dwell),
    so at most 1 s / 0.1 s = 10 changes are possible even if the band were crossed.
    """
    policy = ModePolicy(CFG)
    changes = 0
    for i in range(1000):
        demand = -0.55 if i % 2 else -0.45
        changes += policy.decide(inp(i, demand, 2.0)).changed
    assert changes <= 1
    changes = 0
    for i in range(1000, 2000):
        demand = -0.6 if i % 2 else -0.1
        changes += policy.decide(inp(i, demand, 2.0)).changed
    assert changes <= 10


@pytest.mark.parametrize(('kwargs', 'name'), [
    ({'demand_exit': 0.9}, 'demand_exit'),
    ({'stale_timeout_s': 0.0}, 'stale_timeout_s'),
    ({'spring_angle_max_rad': 0.3}, 'spring_angle_max_rad'),
    ({'min_dwell_s': -1.0}, 'min_dwell_s'),
])
def test_config_refusals(kwargs: dict[str, float], name: str) -> None:
    args = dict(spring_angle_max_rad=4.8, charge_lookahead_rad=0.25, discharge_lookahead_rad=0.2)
    args.update(kwargs)
    with pytest.raises(ConfigError, match=name):
        PolicyConfig(**args)


def test_a_full_spring_launches_at_once_when_the_demand_turns() -> None:
    """Braking fills the spring; the next decision already has a launch demand: the policy
    goes BRAKE -> LAUNCH in that one decision, as §5's step does, not through an idle step."""
    policy = ModePolicy(CFG)
    policy.decide(inp(0, 0.0, 4.0))
    assert policy.decide(inp(200, -2.0, 4.0)).mode is Mode.BRAKE
    d = policy.decide(inp(201, 2.0, 4.55))
    assert (d.mode, d.reason, d.changed) == (Mode.LAUNCH, Reason.LAUNCH_DEMAND, True)


def test_the_compiled_kernel_decides_as_the_controllers_policy() -> None:
    """One implementation, two callers: the controller's ModePolicy (decide_step interpreted,
    on lists) and the cycle evaluation (decide_step compiled by numba, on arrays) must choose
    the same mode and reason, and keep the same state, on every step of a random stream that
    visits every rule: interlocks (NaN, fault, stale, overrun, no data), recovery, the limits
    with look-aheads and hysteresis, demand matching, dwell."""
    import numpy as np

    from rbla_ros import jit
    from rbla_ros.control.policy import decide_step, kernel_config, MODES, REASONS

    if not jit.enabled():
        pytest.skip('numba is not installed: the kernel runs interpreted only')
    compiled = jit.compiled(decide_step)
    assert compiled is not decide_step
    config = PolicyConfig(spring_angle_max_rad=4.8, charge_lookahead_rad=0.25,
                          discharge_lookahead_rad=0.2, charge_lookahead_s=0.01,
                          discharge_lookahead_s=0.01, min_dwell_s=0.05,
                          stale_timeout_s=0.015, recovery_s=0.03)
    policy = ModePolicy(config)
    cfg = np.asarray(kernel_config(config))
    st = np.asarray(policy.state, dtype=np.int64)
    rng = np.random.default_rng(7)
    seen = set()
    theta, now = 2.0, 10 * MS
    for _ in range(20000):
        now += int(rng.integers(1, 12)) * MS
        theta = float(np.clip(theta + rng.normal(0.0, 0.4), -0.5, 5.5))
        roll = rng.random()
        inp_ = PolicyInput(
            now_ns=now, demand=float(rng.choice([-2.0, -0.3, 0.0, 0.3, 2.0])),
            spring_angle_rad=math.nan if roll < 0.01 else theta,
            axle_speed_rad_s=float(rng.uniform(-1.0, 20.0)),
            sample_time_ns=None if roll > 0.995 else now - int(rng.integers(0, 18)) * MS,
            overrun=bool(roll < 0.02), fault='x' if 0.02 < roll < 0.03 else None,
            spring_brake_accel=float(rng.uniform(0, 3)) if roll < 0.3 else None,
            spring_launch_accel=float(rng.uniform(0, 3)) if roll < 0.3 else None)
        want = policy.decide(inp_)
        got = compiled(cfg, st, inp_.now_ns, inp_.demand, inp_.spring_angle_rad,
                       inp_.axle_speed_rad_s, inp_.sample_time_ns is not None,
                       inp_.sample_time_ns or 0, inp_.sample_valid, inp_.overrun,
                       math.nan if inp_.spring_brake_accel is None else inp_.spring_brake_accel,
                       math.nan if inp_.spring_launch_accel is None
                       else inp_.spring_launch_accel, inp_.fault is not None)
        assert (MODES[got[0]], REASONS[got[1]], bool(got[2])) == (
            want.mode, want.reason, want.changed)
        assert st.tolist() == policy.state
        seen.add(want.reason)
    assert seen == set(Reason), set(Reason) - seen
