"""The controller's detections, on samples built from the rig's physics (no ROS).

The rig's strap spring is k r_d^2 = 360 N/m x (0.184 m)^2 = 12.19 N·m/rad about the spool; the
brake gear winds 0.0625 rad per rad of axle (R_s (R_A - R_BB) / 2 with R_BB = 14/16).  Samples
are 5 ms apart, the sensor rate.
"""

from __future__ import annotations

import math

import pytest

from rbla_ros.control.policy import ModePolicy, PolicyConfig, PolicyInput, Reason
from rbla_ros.control.supervision import (
    DISAGREEMENT,
    KINEMATICS,
    NO_ENGAGE,
    Sample,
    SLIP,
    SPRING_BROKEN,
    SPRING_SENSOR,
    SupervisionConfig,
    Supervisor,
)
from rbla_ros.model.drivetrain import Mode

K = 360.0 * 0.184 ** 2
RATES = (0.0625, 0.0, -0.0625)
MS = 1_000_000


def supervisor(**kw: float) -> Supervisor:
    return Supervisor(SupervisionConfig(spring_rates=RATES, **kw),
                      lambda theta: K * theta if theta > 0 else 0.0)


def braking(n: int, *, omega: float = 4 * math.pi, theta0: float = 1.0, t0: int = 0,
            angle: float | None = None, torque: float | None = None,
            engaged: int = 0) -> list[Sample]:
    """n samples of the rig braking at ``omega``: the spring winds at 0.0625 omega."""
    out = []
    for i in range(n):
        theta = theta0 + RATES[engaged] * omega * i * 0.005
        out.append(Sample(t0 + i * 5 * MS, omega, theta if angle is None else angle,
                          K * theta if torque is None else torque, engaged, False))
    return out


def run(sup: Supervisor, samples: list[Sample], gear: int = 0) -> list[object]:
    sup.command(gear, samples[0].stamp_ns)
    return [sup.update(s) for s in samples]


def test_consistent_samples_raise_nothing() -> None:
    sup = supervisor()
    assert all(d is None for d in run(sup, braking(400)))


def test_a_frozen_spring_angle_is_caught_by_its_torque() -> None:
    """Frozen at 1 rad while the spring winds at 0.785 rad/s, the torque grows 9.57 N·m/s away
    from the angle's 12.19 N·m: the 0.5 N·m + 3 % tolerance (0.87 N·m) is passed after 91 ms,
    and confirmed 20 ms later."""
    sup = supervisor()
    samples = [Sample(s.stamp_ns, s.axle_speed_rad_s, 1.0, s.spring_torque_nm, 0, False)
               for s in braking(100)]
    found = run(sup, samples)
    first = next(i for i, d in enumerate(found) if d is not None)
    assert found[first].finding == SPRING_SENSOR  # type: ignore[attr-defined]
    expected = (0.5 + 0.03 * K) / (K * 0.0625 * 4 * math.pi) + 0.020
    assert first * 0.005 == pytest.approx(expected, abs=0.0051)


def test_a_snapped_strap_is_broken_not_a_sensor_fault_and_latches() -> None:
    sup = supervisor(hold_s=0.1)
    found = run(sup, braking(10, torque=0.0, theta0=3.0))
    assert found[-1].finding == SPRING_BROKEN  # type: ignore[attr-defined]
    assert run(sup, braking(100, t0=50 * MS, theta0=3.0))[-1] is not None  # latched
    assert str(sup.clear()).startswith(SPRING_BROKEN) and sup.detection is None


def test_a_biased_angle_is_caught_within_the_confirmation_time() -> None:
    sup = supervisor()
    samples = [Sample(s.stamp_ns, s.axle_speed_rad_s, s.spring_angle_rad - 0.6,
                      s.spring_torque_nm, 0, False) for s in braking(10)]
    found = run(sup, samples)
    # 0.6 rad is 7.3 N·m off at once; 20 ms of confirmation is the 5th sample after the first.
    assert found[3] is None and found[4].finding == SPRING_SENSOR  # type: ignore[attr-defined]


def test_a_frozen_axle_speed_is_caught_by_the_kinematics_once_the_spring_moves() -> None:
    """The axle speed reads 0 while the spring winds 0.785 rad/s: 0.0785 rad in a 0.1 s window,
    over the 0.05 rad tolerance; the torque agrees with the angle, so only kinematics fires."""
    sup = supervisor()
    samples = [Sample(s.stamp_ns, 0.0, s.spring_angle_rad, s.spring_torque_nm, 0, False)
               for s in braking(100)]
    found = [d for d in run(sup, samples) if d is not None]
    assert found and found[0].finding == KINEMATICS  # type: ignore[attr-defined]


def test_a_derailleur_that_does_not_engage_or_slips() -> None:
    sup = supervisor()
    # Brake commanded, idle stays engaged: 0.5 s and 2 pi of travel (0.5 s at 4 pi) needed.
    found = run(sup, braking(200, engaged=1), gear=0)
    first = next(i for i, d in enumerate(found) if d is not None)
    assert found[first].finding == NO_ENGAGE  # type: ignore[attr-defined]
    assert first * 0.005 == pytest.approx(0.5 + 0.02, abs=0.0051)
    # A command sent into a 0.3 s gap in the stream (the bus was down): its 0.5 s start again
    # from the first sample after the gap.
    gap = supervisor()
    gap.command(0, 0)
    for sample in braking(10, engaged=1) + braking(200, engaged=1, t0=350 * MS):
        found_gap = gap.update(sample)
        if found_gap is not None:
            break
    assert found_gap is not None and found_gap.since_ns == pytest.approx(
        (350 + 520) * MS, abs=5 * MS)
    slip = supervisor()
    samples = braking(20, engaged=1) + braking(20, engaged=0, t0=100 * MS, theta0=1.0)
    found = run(slip, samples, gear=1)
    assert found[-1].finding == SLIP  # type: ignore[attr-defined]
    # The previous command's shift finishing just after a new command is not a slip.
    late = supervisor()
    late.command(0, 0)
    for s in braking(10, engaged=1):
        late.update(s)
    late.command(1, 50 * MS)
    assert all(late.update(s) is None
               for s in braking(5, engaged=0, t0=55 * MS, theta0=1.0))


def test_a_detection_idles_the_policy_and_an_interlock_needs_recovery() -> None:
    """After an interlock the policy stays idle for recovery_s (0.25 s) of clean samples."""
    policy = ModePolicy(PolicyConfig(spring_angle_max_rad=4.8, recovery_s=0.25, min_dwell_s=0.0))

    def decide(t_ms: int, fault: str | None = None) -> Reason:
        return policy.decide(PolicyInput(now_ns=t_ms * MS, demand=-2.0, spring_angle_rad=1.0,
                                         axle_speed_rad_s=10.0, sample_time_ns=t_ms * MS,
                                         fault=fault)).reason

    assert decide(0) is Reason.BRAKE_DEMAND
    assert decide(5, 'spring sensor: x') is Reason.DETECTED and policy.mode is Mode.IDLE
    assert decide(250) is Reason.RECOVERING
    assert decide(255) is Reason.BRAKE_DEMAND


def test_a_gap_in_the_stream_is_not_a_kinematic_fault() -> None:
    """The emulated rig stalled for 0.3 s and skipped the steps it could not catch up on: the
    stamps jump by 300 ms while the spring moved as if 5 ms had passed.  Integrated across the
    gap the axle speed would say 0.0625 x 4 pi x 0.3 = 0.236 rad, far past the 0.05 rad
    tolerance; but across a gap (over stream_gap_s = 50 ms) the axle's motion is unknown, so
    nothing is found.  A frozen axle speed without a gap is still caught (the test above)."""
    sup = supervisor()
    before = braking(40)
    last = before[-1]
    after = braking(60, t0=last.stamp_ns + 300 * MS,
                    theta0=last.spring_angle_rad + RATES[0] * 4 * math.pi * 0.005)
    assert all(d is None for d in run(sup, before + after))


def _quantized(samples: list[Sample]) -> list[Sample]:
    """As the CAN signals carry them: the angle to 0.2 mrad, the axle speed to 0.01 rad/s."""
    return [Sample(x.stamp_ns, round(x.axle_speed_rad_s / 0.01) * 0.01,
                   round(x.spring_angle_rad / 0.0002) * 0.0002, x.spring_torque_nm, x.engaged,
                   x.shifting) for x in samples]


def _first(found: list[object]) -> tuple[int, str]:
    i = next(i for i, d in enumerate(found) if d is not None)
    return i, found[i].finding  # type: ignore[attr-defined]


@pytest.mark.parametrize(('sensor', 'error'), [
    ('axle', 1.2), ('axle', 0.8), ('axle', 1.32), ('angle', 1.2), ('angle', 0.8)])
def test_a_persistent_20_percent_disagreement_is_found_within_half_a_second(
        sensor: str, error: float) -> None:
    """The rig braking at 4 pi rad/s (the spring winds at 0.785 rad/s), quantized as on the
    bus, no torque sensor (so only the kinematics can tell).  From 1 s on one sensor reads
    ``error`` times its true change (the axle speed, or the angle's motion since the fault).
    The old 0.1 s window allows 0.05 rad + 10 %, and 20 % of 0.0785 rad is 0.016 rad: it
    cannot see this.  The CUSUM adds at least 0.1 p - 0.4 mrad a 50 ms window (p >= 0.8 *
    39.3 mrad = 31.4 mrad: 2.7 mrad), so it crosses 10 mrad within 4 windows (0.2 s) and is
    confirmed 0.12 s later: within 0.5 s of the fault, named as the sensors' disagreement."""
    sup = supervisor()
    healthy = braking(400, torque=math.nan)
    onset = 200
    samples = []
    for i, x in enumerate(healthy):
        if i < onset:
            samples.append(x)
        elif sensor == 'axle':
            samples.append(Sample(x.stamp_ns, x.axle_speed_rad_s * error, x.spring_angle_rad,
                                  math.nan, 0, False))
        else:
            base = healthy[onset].spring_angle_rad
            samples.append(Sample(x.stamp_ns, x.axle_speed_rad_s,
                                  base + error * (x.spring_angle_rad - base), math.nan, 0,
                                  False))
    i, finding = _first(run(sup, _quantized(samples)))
    assert finding == DISAGREEMENT
    assert onset * 0.005 < i * 0.005 <= onset * 0.005 + 0.5
    assert sup.detection is not None and sup.detection.finding == DISAGREEMENT  # latched


def test_a_bias_on_the_axle_speed_is_found_where_the_old_window_missed_it() -> None:
    """Issue 19's trial: +4 rad/s on 12.57 rad/s (+32 %) mid-brake, with the torque sensor
    (which agrees with the angle: both are true).  Found, as a disagreement, within 0.5 s."""
    sup = supervisor()
    samples = [x if i < 200 else Sample(x.stamp_ns, x.axle_speed_rad_s + 4.0,
                                        x.spring_angle_rad, x.spring_torque_nm, 0, False)
               for i, x in enumerate(braking(400))]
    i, finding = _first(run(sup, _quantized(samples)))
    assert finding == DISAGREEMENT and 1.0 < i * 0.005 <= 1.5


def test_a_healthy_quantized_stream_with_gaps_and_shifts_raises_nothing() -> None:
    """60 s of braking and launching, quantized, with a 100 ms gap every 2 s and a gear
    change every 5 s: the sums stay under the threshold (a healthy stream's residual is its
    quantization, inside the noise allowance)."""
    sup = supervisor()
    t, theta, found = 0, 1.0, []
    samples: list[Sample] = []
    for k in range(60 * 200):
        gear = 0 if (k // 1000) % 2 == 0 else 2
        omega = 4 * math.pi * (1.0 + 0.3 * math.sin(k * 0.005))
        if k % 400 == 0 and k:
            t += 100 * MS  # a gap
        theta += RATES[gear] * omega * 0.005
        samples.append(Sample(t, omega, theta, K * theta, gear, False))
        t += 5 * MS
    for x in _quantized(samples):
        sup.command(x.engaged or 0, x.stamp_ns)  # the controller's command, then its sample
        found.append(sup.update(x))
    assert all(d is None for d in found), next(d for d in found if d is not None)
    assert min(x.spring_angle_rad for x in samples) > 0.8  # never near empty
