"""The CAN codec without a bus: DBC round trip, E2E profile 2, and the receive checks.

The CRC is recomputed here from the AUTOSAR E2E profile 2 definition (CRC-8, polynomial 0x2F,
initial value 0xFF, final XOR 0xFF, over payload bytes 1..7 followed by the data ID), written
out bit by bit below, not taken from the code under test.
"""

from __future__ import annotations

import math
import random

from conftest import ROOT
import pytest

from rbla_ros.can.codec import (
    CanCodec,
    CounterCheck,
    encode_state,
    profile2_crc,
    RigState,
    SampleClock,
    StateAssembler,
)
from rbla_ros.errors import ConfigError, FrameError

DBC = ROOT / 'config' / 'rbla_rig.dbc'


def crc8_2f(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


@pytest.fixture(scope='module')
def codec() -> CanCodec:
    return CanCodec(DBC)


def test_every_signal_round_trips_within_one_scale_step(codec: CanCodec) -> None:
    """encode -> python-can virtual bus -> decode, for every signal of every frame: the
    minimum, the maximum and 48 random values each, back within one scale step."""
    import can

    rng = random.Random(7)
    with can.Bus(interface='virtual', channel='round_trip') as tx, \
            can.Bus(interface='virtual', channel='round_trip') as rx:
        _round_trips(codec, rng, tx, rx)


def _round_trips(codec: CanCodec, rng: random.Random, tx: object, rx: object) -> None:
    import can

    for message in codec.db.messages:
        for trial in range(50):
            values = {}
            for signal in message.signals:
                if signal.name.endswith(('_CRC', '_Counter')):
                    continue
                low, high = float(signal.minimum), float(signal.maximum)
                values[signal.name] = (low if trial == 0 else high if trial == 1
                                       else rng.uniform(low, high))
            frame = codec.encode(message.name, values, counter=trial % 16)
            tx.send(can.Message(arbitration_id=frame.frame_id, data=frame.data,  # type: ignore
                                is_extended_id=False))
            got = rx.recv(timeout=1.0)  # type: ignore[attr-defined]
            assert got is not None and got.arbitration_id == frame.frame_id
            name, decoded = codec.decode(got.arbitration_id, bytes(got.data))
            assert name == message.name
            for signal in message.signals:
                if signal.name in values:
                    assert abs(decoded[signal.name] - values[signal.name]) <= signal.scale, \
                        (message.name, signal.name)


def test_profile2_crc_and_data_ids(codec: CanCodec) -> None:
    """Byte 0 is CRC-8/0x2F over bytes 1..7 and DataIDList[counter] = base + counter."""
    bases = {'RigStateA': 16, 'RigStateB': 32, 'RigStateC': 48, 'RigStateD': 96,
             'GearCommand': 64, 'GearStatus': 80}
    for name, base in bases.items():
        message = codec.by_name[name]
        values = {s.name: 0.0 for s in message.signals if not s.name.endswith(('_CRC',
                                                                                  '_Counter'))}
        for counter in range(16):
            frame = codec.encode(name, values, counter)
            assert frame.data[1] & 0x0F == counter
            assert frame.data[0] == crc8_2f(frame.data[1:8] + bytes([(base + counter) % 256]))
    assert not codec.protected('RigHeartbeat')


def test_profile2_crc_is_cantools_own() -> None:
    """The codec's table-driven CRC is cantools.autosar's profile 2 CRC, for every data ID and
    counter nibble and for random payloads of the DBC's 8 bytes (and of 2 and 5: the CRC covers
    whatever follows byte 0)."""
    from cantools.autosar.end_to_end import compute_profile2_crc

    rng = random.Random(7)
    for data_id in range(256):
        for _ in range(8):
            payload = bytes(rng.randrange(256) for _ in range(rng.choice((2, 5, 8, 8, 8))))
            assert profile2_crc(payload, data_id) == compute_profile2_crc(payload, data_id)


def test_out_of_range_names_the_signal(codec: CanCodec) -> None:
    with pytest.raises(FrameError, match='AxleSpeed') as err:
        codec.encode('RigStateA', {'AxleSpeed': 400.0, 'SpringAngle': 1.0, 'AxleTorque': 0.0})
    assert err.value.kind == 'range'
    with pytest.raises(FrameError, match='GearIndex'):
        codec.encode('GearCommand', {'GearIndex': 16})


def test_bad_frames_are_classified(codec: CanCodec) -> None:
    good = codec.encode('GearCommand', {'GearIndex': 2}, counter=3)
    flipped = bytearray(good.data)
    flipped[2] ^= 0x01
    cases = [(0x7FF, good.data, 'unknown_id'), (good.frame_id, good.data[:7], 'dlc'),
             (good.frame_id, bytes(flipped), 'crc')]
    for frame_id, data, kind in cases:
        with pytest.raises(FrameError) as err:
            codec.decode(frame_id, data)
        assert err.value.kind == kind


def test_counter_check() -> None:
    strict = CounterCheck(1)
    strict.check('GearCommand', 14)
    strict.check('GearCommand', 15)
    strict.check('GearCommand', 0)  # wraps
    with pytest.raises(FrameError, match='repeated'):
        strict.check('GearCommand', 0)
    with pytest.raises(FrameError, match='2 frames missing'):
        strict.check('GearCommand', 3)
    tolerant = CounterCheck(3)
    tolerant.check('RigStateA', 1)
    tolerant.check('RigStateA', 4)  # two lost: within tolerance
    with pytest.raises(FrameError):
        tolerant.check('RigStateA', 8)
    with pytest.raises(Exception, match='counter_tolerance'):
        CounterCheck(0)


def test_state_frames_assemble_into_one_sample(codec: CanCodec) -> None:
    state = RigState(axle_speed=12.5664, spring_angle=4.7351, axle_torque=-0.73,
                     axle_angle=78.125, spring_torque=238.91, spring_speed=-3.2,
                     handle_torque=15.59, demand=-2.0, sample_time_us=(1 << 32) + 5)
    assembler = StateAssembler()
    frames = encode_state(codec, state, counter=9)
    results = [assembler.add(*codec.decode(f.frame_id, f.data)) for f in reversed(frames)]
    assert results[:3] == [None, None, None]
    got = results[3]
    assert got is not None
    assert got.axle_speed == pytest.approx(12.57, abs=0.01)
    assert got.spring_angle == pytest.approx(4.7351, abs=2e-4)
    assert got.spring_torque == pytest.approx(238.91, abs=0.01)
    assert got.handle_torque == pytest.approx(15.59, abs=1e-3)
    assert got.demand == pytest.approx(-2.0) and got.sample_time_us == 5  # wrapped at 2^32


def test_sample_clock_wraps_late_samples_and_jumps() -> None:
    """Stamps follow the rig's clock: +1 ms per 1000 us, across the 2^32 us wrap; an older
    sample lands before the last; a 10 s jump (beyond the 50 ms limit) re-anchors on now.
    drift_ppm 0 here, so the offset only ever falls."""
    clock = SampleClock(max_step_us=50_000, drift_ppm=0.0)
    now = 5_000_000_000
    assert clock.stamp_ns(4_000, now) == now  # first: the receiver's time
    assert clock.stamp_ns(5_000, now + 1_000_007) == now + 1_000_000  # arrived 7 ns later
    wrap = SampleClock(max_step_us=50_000, drift_ppm=0.0)
    wrap.stamp_ns((1 << 32) - 500, now)
    assert wrap.stamp_ns(500, now + 1_000_000) == now + 1_000_000  # 1000 us across the wrap
    assert wrap.stamp_ns((1 << 32) - 1500, now + 1_000_000) == now - 1_000_000  # late, older
    assert wrap.stamp_ns(1_500, now + 2_000_000) == now + 2_000_000  # the late one moved nothing
    assert wrap.stamp_ns(1_500 + 10_000_000, now + 99) == now + 99  # a jump: re-anchored
    assert wrap.reanchors == 1
    wrap.reset()
    assert wrap.stamp_ns(1_501 + 10_000_000, now + 123) == now + 123


def test_sample_clock_slews_to_the_fastest_arrival() -> None:
    """Samples every 1 ms; the first arrives 2.5 ms late, the rest 0.2 ms late, and one in
    the middle is stalled by 30 ms.  The offset starts at 2.5 ms and falls by at most 10% of a
    step (0.1 ms) per sample, less the 200 ppm drift allowance (+0.2 us per step): 0.0998 ms a
    sample, so after 23 samples it is at the floor, 0.2 ms.  The stall moves nothing.  Every
    stamp interval is within 1 ms - 0.0998 ms and 1 ms + 0.2 us."""
    base = 10_000_000_000
    clock = SampleClock(max_step_us=50_000, drift_ppm=200.0, slew=0.1)
    delays = [2_500_000] + [200_000] * 39
    delays[30] = 30_000_000
    stamps = [clock.stamp_ns(1000 * i, base + 1_000_000 * i + d) for i, d in enumerate(delays)]
    assert stamps[0] == base + 2_500_000
    assert stamps[1] == base + 1_000_000 + 2_500_000 + 200 - 100_000
    assert stamps[24] - (base + 24_000_000) == 200_000  # 2.3 ms / 0.0998 ms = 23.05 steps
    assert stamps[31] - (base + 31_000_000) == 200_000  # the stalled one moved nothing
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert min(gaps) >= 1_000_000 - 99_800 and max(gaps) <= 1_000_200


def test_a_sample_missing_a_part_is_given_up_not_completed_16_samples_later() -> None:
    """Sample 3's A frame is lost.  Its B, C and D wait for it; 16 samples later the counter
    is 3 again (4 bits), and without giving up that A would complete the old sample: sample
    19's values with sample 3's stamp, 80 ms old.  Once frames 5 samples newer arrive, sample
    3 cannot complete (no frame comes that late) and its parts go (counted)."""
    from rbla_ros.can.codec import StateAssembler

    def parts(n: int) -> dict[str, dict[str, float]]:
        c = n % 16
        return {'RigStateA': {'RigStateA_Counter': c, 'AxleSpeed': float(n), 'SpringAngle': 0.0,
                              'AxleTorque': 0.0},
                'RigStateB': {'RigStateB_Counter': c, 'AxleTurnAngle': 0.0, 'AxleTurns': 0,
                              'SpringTorque': 0.0},
                'RigStateC': {'RigStateC_Counter': c, 'SpringSpeed': 0.0, 'HandleTorque': 0.0},
                'RigStateD': {'RigStateD_Counter': c, 'Demand': 0.0,
                              'SampleTimeUs': n * 5000}}

    asm = StateAssembler()
    done = []
    for n in range(24):
        for name, values in parts(n).items():
            if n == 3 and name == 'RigStateA':
                continue  # lost
            state = asm.add(name, values)
            if state is not None:
                done.append((state.sample_time_us, state.axle_speed))
    assert all(t == 5000 * speed for t, speed in done), done  # each stamp with its own values
    assert len(done) == 23 and asm.incomplete == 1


def test_the_link_counts_given_up_samples_across_a_time_out(codec: CanCodec) -> None:
    """The controller side's link, as the bridge feeds it: sample 2 loses its RigStateA and
    samples 3..9 come (counter tolerance 2, so sample 3's A is taken; sample 3 completing gives
    sample 2 up: 1).  The bus falls silent past the RX timeout (the assembler forgets its
    parts), then sample 10 loses its A as well and samples 11..16 come: 2 in all, not 1."""
    from rbla_ros.can.codec import STATE_FRAMES
    from rbla_ros.can.link import CanLink

    link = CanLink(codec, 'controller', rx_timeout_s=0.05, counter_tolerance=2)
    now = 0.0

    def send(n: int, lose_a: bool) -> None:
        nonlocal now
        state = RigState(axle_speed=float(n), spring_angle=0.0, axle_torque=0.0, axle_angle=0.0,
                         spring_torque=0.0, spring_speed=0.0, handle_torque=0.0, demand=0.0,
                         sample_time_us=5000 * n)
        for frame in encode_state(codec, state, counter=n % 16):
            if lose_a and frame.frame_id == codec.by_name['RigStateA'].frame_id:
                continue
            got = link.receive(frame.frame_id, frame.data, now)
            if got is not None and got.name in STATE_FRAMES:
                link.assembler.add(got.name, got.values)
        now += 0.005

    for n in range(10):
        send(n, lose_a=n == 2)
    assert link.incomplete_samples == 1
    now += 0.2
    assert link.check_timeout(now)
    for n in range(10, 17):
        send(n, lose_a=n == 10)
    assert link.incomplete_samples == 2


def _rig_failsafe(**kw: float) -> object:
    from rbla_ros.can.failsafe import FailSafeConfig

    args = dict(command_cycle_s=0.01, heartbeat_cycle_s=0.1, rx_timeout_s=0.05,
                stop_rad=0.9 / 0.184, room_rad=0.2, brake_rate=0.0625,
                shift_travel_rad=math.pi, max_axle_speed_rad_s=4 * math.pi, shift_time_s=0.02,
                idle_gear=1, brake_gear=0)
    args.update(kw)
    return FailSafeConfig.derive(**args)  # type: ignore[arg-type]


def test_the_rig_failsafe_times_are_derived_and_checked_against_the_stop() -> None:
    """The rig: GearCommand every 10 ms, ControllerHeartbeat every 100 ms, RX timeout 50 ms;
    the strap's stop at 0.9 / 0.184 = 4.8913 rad; the brake winds 0.0625 rad per axle rad at
    up to 4 pi rad/s (0.785 rad/s).  Heartbeats are lost after 3 cycles (0.3 s), and commands
    are taken again after 0.3 s heard (more than the 20 ms shift).  The interlock: the stop
    less one shift's travel in the brake gear (0.0625 pi = 0.19635 rad) and 0.05 rad, 4.6450
    rad.  The bound: a 50 ms silence winds 0.039 rad of the 0.2 rad slip margin; a 0.3 s RX
    timeout would wind 0.236 rad, past it, and is refused naming the parameter."""
    cfg = _rig_failsafe()
    assert (cfg.command_timeout_s, cfg.heartbeat_timeout_s, cfg.rehear_s) == (  # type: ignore[attr-defined]
        0.05, pytest.approx(0.3), pytest.approx(0.3))
    assert cfg.interlock_rad == pytest.approx(4.8913 - 0.19635 - 0.05, abs=1e-4)  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match='can_rx_timeout_s'):
        _rig_failsafe(rx_timeout_s=0.3)
    with pytest.raises(ConfigError, match='can_rx_timeout_s'):
        _rig_failsafe(rx_timeout_s=0.015)  # under two command cycles


def test_the_rig_idles_itself_when_the_controller_falls_silent_and_waits_to_hear_it() -> None:
    """Commands every 10 ms and heartbeats every 100 ms, the last at 0.99 s.  At 1.03 s (40 ms
    of silence) the rig still follows; at 1.05 s (60 ms, past the 50 ms timeout) it commands
    idle itself, once, and refuses commands.  Heard again from 2.0 s, it takes commands only once
    heard for 0.3 s (at 2.31 s); a second silence trips it again."""
    from rbla_ros.can.failsafe import RigFailSafe

    safe = RigFailSafe(_rig_failsafe())  # type: ignore[arg-type]
    assert safe.state == 'waiting' and safe.tick(0.0, 1.0, 1) is None

    def hear(t0: float, t1: float) -> None:
        for k in range(round((t1 - t0) / 0.01)):
            t = t0 + k * 0.01
            safe.heard_command(t)
            if k % 10 == 0:
                safe.heard_heartbeat(t)
            assert safe.tick(t, 2.0, 0) is None

    hear(0.0, 1.0)
    assert safe.state == 'following' and safe.allow(0, 2.0)
    assert safe.tick(1.03, 2.0, 0) is None
    assert safe.tick(1.05, 2.0, 0) == 1 and safe.trips == 1
    assert safe.tick(1.07, 2.0, 1) is None  # idle commanded once
    assert not safe.allow(0, 2.0) and safe.active
    hear(2.0, 2.29)
    assert safe.state == 'hearing' and not safe.allow(0, 2.0)
    safe.heard_command(2.31)
    assert safe.tick(2.31, 2.0, 1) is None and safe.state == 'following' and safe.allow(0, 2.0)
    assert safe.tick(2.37, 2.0, 0) == 1 and safe.trips == 2
    assert 'no GearCommand for 0.060 s' in safe.describe()  # the last command at 2.31 s


def test_the_rig_refuses_the_brake_near_its_stop_whatever_is_commanded() -> None:
    """Braking at 4.65 rad, past the 4.645 rad interlock: the rig idles itself and refuses
    brake commands there; idle and launch are still taken.  Below it, brake is taken."""
    from rbla_ros.can.failsafe import RigFailSafe

    safe = RigFailSafe(_rig_failsafe())  # type: ignore[arg-type]
    safe.heard_command(0.0)
    safe.heard_heartbeat(0.0)
    assert safe.tick(0.005, 4.65, 0) == 1 and safe.interlocks == 1
    assert not safe.allow(0, 4.65) and safe.allow(1, 4.65) and safe.allow(2, 4.65)
    assert safe.allow(0, 4.5) and safe.tick(0.01, 4.5, 0) is None
