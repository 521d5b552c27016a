"""Fault injection in the core: the schedule, each fault on the model and sensors, and the bus.

The bus faults are observed as an independent party would: a python-can listener on the same
virtual bus, decoding with cantools and checking the E2E CRC with cantools' own profile-2
function, never through rbla_ros's codec.
"""

from __future__ import annotations

import math
from pathlib import Path

import can
import cantools
from cantools.autosar.end_to_end import check_profile2_crc
from conftest import ROOT
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.faults.injector import FaultInjector
from rbla_ros.faults.plant import PlantFaults
from rbla_ros.faults.schedule import FaultSchedule
from rbla_ros.faults.sensors import SensorFaults
from rbla_ros.faults.spec import CLASSES, KINDS, parse_faults
from rbla_ros.model.drivetrain import Transmission
from rbla_ros.model.rig import Drive, RigConfig, RigModel
from rbla_ros.model.springs import StrapSpring

DBC = ROOT / 'config' / 'rbla_rig.dbc'
TRANS = Transmission(ratio_a=1.0, sprocket_ratios=(0.875, 1.0, 1.125), spring_ratio=1.0,
                     wind_direction=-1, brake_gear=0, idle_gear=1, launch_gear=2)
SPRING = StrapSpring(stiffness_n_per_m=360.0, spool_radius_m=0.184, strap_length_m=0.9)


def faults(*items: dict[str, object], seed: int = 0) -> FaultSchedule:
    return FaultSchedule.from_mapping({'faults': list(items), 'seed': seed})


# -- the schedule ---------------------------------------------------------------------------

@pytest.mark.parametrize(('item', 'key'), [
    ({'kind': 'melt', 'start_s': 1}, 'faults[0].kind'),
    ({'kind': 'noise', 'target': 'spring_angle', 'start_s': 1}, 'faults[0].sigma'),
    ({'kind': 'freeze', 'target': 'handle', 'start_s': 1}, 'faults[0].target'),
    ({'kind': 'bus_off', 'target': 'axle_speed', 'start_s': 1}, 'faults[0].target'),
    ({'kind': 'bias', 'target': 'axle_speed', 'offset': 'a lot', 'start_s': 1},
     'faults[0].offset'),
    ({'kind': 'dropout', 'target': 'axle_speed'}, 'faults[0].start_s'),
    ({'kind': 'dropout', 'target': 'axle_speed', 'start_s': 1, 'duration_s': 0},
     'faults[0].duration_s'),
    ({'kind': 'duplicate', 'probability': 1.5, 'start_s': 1}, 'faults[0].probability'),
    ({'kind': 'slip', 'start_s': 1, 'speed': 3}, 'faults[0].speed'),
])
def test_a_bad_fault_is_refused_naming_its_key(item: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_faults([item])
    assert err.value.name == key, str(err.value)


def test_every_class_has_kinds_and_windows_are_half_open() -> None:
    assert {cls for cls, _ in KINDS.values()} == set(CLASSES)
    (f,) = parse_faults([{'kind': 'freeze', 'target': 'axle_speed', 'start_s': 1.0,
                          'duration_s': 0.5}])
    assert (f.active(0.999), f.active(1.0), f.active(1.499), f.active(1.5)) == (
        False, True, True, False)
    (snap,) = parse_faults([{'kind': 'strap_break', 'start_s': 2.0}])
    assert snap.end_s == math.inf  # a snapped strap stays snapped


def test_the_same_seed_gives_the_same_noise_and_another_seed_other_noise() -> None:
    item = {'kind': 'noise', 'target': 'spring_angle', 'start_s': 0.0, 'sigma': 0.1}

    def draws(seed: int) -> list[float]:
        s = SensorFaults(faults(item, seed=seed).faults, seed)
        return [s.apply(i * 0.01, 0.0, 1.0)[1] for i in range(200)]

    assert draws(7) == draws(7)
    assert draws(7) != draws(8)
    d = draws(7)
    mean = sum(d) / len(d)
    sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1))
    # 200 draws of N(1, 0.1): the sample sd is within 0.1 (1 +- 4/sqrt(2*199)) at 4 sigma.
    assert abs(mean - 1.0) < 4 * 0.1 / math.sqrt(200) and 0.08 < sd < 0.12


def test_each_sensor_fault_changes_only_its_signal_as_specified() -> None:
    """Axle 10 rad/s, spring 2.345 rad; each fault from t = 1 s for 1 s on one signal."""
    def one(kind: str, target: str, **p: float) -> tuple[list[float], list[float]]:
        s = SensorFaults(faults({'kind': kind, 'target': target, 'start_s': 1.0,
                                 'duration_s': 1.0, **p}).faults, 0)
        got = [s.apply(t, 10.0 + t, 2.345 + t) for t in (0.5, 1.0, 1.5, 2.5)]
        return [g[0] for g in got], [g[1] for g in got]

    axle, spring = one('dropout', 'spring_angle')
    assert axle == [10.5, 11.0, 11.5, 12.5] and math.isnan(spring[1]) and math.isnan(spring[2])
    axle, spring = one('freeze', 'axle_speed')
    assert axle == [10.5, 11.0, 11.0, 12.5]
    assert spring == pytest.approx([2.845, 3.345, 3.845, 4.845])
    _, spring = one('bias', 'spring_angle', offset=-0.6)
    assert spring[1:3] == pytest.approx([3.345 - 0.6, 3.845 - 0.6])
    assert spring[3] == pytest.approx(4.845)
    _, spring = one('quantize', 'spring_angle', step=0.5)
    assert spring[1:3] == [3.5, 4.0]
    axle, _ = one('sign_flip', 'axle_speed')
    assert axle == [10.5, -11.0, -11.5, 12.5]


def _rig(**kw: float) -> RigModel:
    return RigModel(RigConfig(transmission=TRANS, spring=SPRING, **kw))


def test_derailleur_faults_on_the_model() -> None:
    """At 4 pi rad/s the shift's half turn takes 0.25 s (> shift_time_s 0.02 s)."""
    def run(kind: str, *, until: float = 1.0, **p: float) -> tuple[RigModel, list[tuple[float,
                                                                                        int]]]:
        rig = _rig()
        pf = PlantFaults(faults({'kind': kind, 'start_s': 0.0, 'duration_s': 0.8, **p}).faults,
                         idle_gear=1, brake_gear=0, mechanism=True)
        engaged = []
        for i in range(int(until * 1000)):
            t = i * 1e-3
            pf.apply(t, rig)
            if i == 100:
                rig.request_gear(0)  # brake at 0.1 s
            rig.advance(1e-3, Drive.SPEED, 4 * math.pi)
            engaged.append((round(t + 1e-3, 3), rig.engaged_gear))
        return rig, engaged

    def first(engaged: list[tuple[float, int]], gear: int) -> float:
        return next(t for t, g in engaged if g == gear)

    _, healthy = run('drag_rise', torque_nm=0.0)
    # From rest the axle reaches 4 pi at 40 rad/s^2 by t1 = 0.314 s, having turned
    # 20 (t1^2 - 0.01) rad since the request at 0.1 s; the rest of the half turn at 4 pi rad/s.
    t1 = 4 * math.pi / 40
    done = t1 + (math.pi - 20 * (t1 ** 2 - 0.01)) / (4 * math.pi)
    assert first(healthy, 0) == pytest.approx(done, abs=2e-3)
    rig, engaged = run('no_engage')
    assert all(g == 1 for _, g in engaged) and not rig.derailleur.shifting
    _, late = run('late_engage', delay_s=0.5)
    assert first(late, 0) == pytest.approx(0.1 + 0.02 + 0.5, abs=2e-3)  # time, not travel, rules
    rig, stuck = run('stuck_shifting')
    assert all(g == 1 for t, g in stuck if t <= 0.8) and rig.engaged_gear == 0  # done after 0.8
    rig, slipped = run('slip', until=0.05)
    assert slipped[0][1] == 0  # idle slips onto the brake sprocket at once ...
    assert rig.derailleur.target == 1 and rig.derailleur.shifting  # ... and shifts back


def test_mechanism_faults_on_the_model() -> None:
    rig = _rig(drag_torque_nm=0.73)
    rig.request_gear(0)
    for _ in range(2000):
        rig.advance(1e-3, Drive.SPEED, 4 * math.pi)
    theta = rig.spring_angle_rad
    stored = 0.5 * SPRING.torsional_stiffness_nm_per_rad * theta ** 2
    pf = PlantFaults(faults({'kind': 'drag_rise', 'start_s': 0.0, 'duration_s': 1.0,
                             'torque_nm': 2.0}, {'kind': 'handle_stop', 'start_s': 1.0,
                                                 'duration_s': 0.5},
                            {'kind': 'strap_break', 'start_s': 2.0}).faults,
                     idle_gear=1, brake_gear=0, mechanism=True)
    before = rig.handle_torque_nm
    pf.apply(0.0, rig)
    rig.advance(1e-3, Drive.SPEED, 4 * math.pi)
    # At constant speed the operator's torque carries the drag: 2 N·m more of it.
    assert rig.handle_torque_nm - before == pytest.approx(2.0, abs=0.02)
    pf.apply(1.0, rig)
    rig.advance(1e-3, Drive.SPEED, 4 * math.pi)
    assert rig.axle_speed_rad_s == 0.0 and rig.jammed
    pf.apply(2.0, rig)
    assert rig.spring_torque_nm == 0.0 and rig.spring_energy_j == 0.0
    assert rig.fault_loss_j >= 0.95 * stored
    with pytest.raises(ConfigError, match='needs the rig'):
        PlantFaults(faults({'kind': 'handle_stop', 'start_s': 0.0}).faults, idle_gear=1,
                    brake_gear=0, mechanism=False)
    with pytest.raises(ConfigError, match='no bus'):
        FaultInjector(faults({'kind': 'bus_off', 'start_s': 0.0}), idle_gear=1, brake_gear=0,
                      mechanism=True, bus=False)


# -- the bus, seen by an independent listener -------------------------------------------------

class RigSide:
    """The plant side the CAN port needs: a rig stepping at 5 ms ticks (no ROS)."""

    def __init__(self) -> None:
        from rbla_ros.model.rig import OperatedRig, OperatorPhase, OperatorProfile

        self.rig = OperatedRig(RigConfig(transmission=TRANS, spring=SPRING), OperatorProfile(
            (OperatorPhase('spin', Drive.SPEED, 4 * math.pi, 0.0, 100.0),)))
        self.t = 0.0

    @property
    def model_time_s(self) -> float:
        return self.t

    def apply_gear_command(self, gear: int) -> None:
        self.rig.request_gear(gear)

    def rig_sample(self) -> tuple[object, int]:
        from rbla_ros.can.codec import RigState

        r = self.rig
        return RigState(axle_speed=r.axle_speed_rad_s, spring_angle=r.spring_angle_rad,
                        axle_torque=r.axle_torque_nm, axle_angle=r.axle_angle_rad,
                        spring_torque=r.spring_torque_nm, spring_speed=r.spring_speed_rad_s,
                        handle_torque=r.handle_torque_nm, demand=0.0,
                        sample_time_us=int(self.t * 1e6)), r.engaged_gear

    def get_logger(self) -> object:
        import logging

        return logging.getLogger('rig')


def bus_run(items: list[dict[str, object]], *, channel: str, seed: int = 0,
            seconds: float = 2.0, gear: int | None = None,
            truth: list[tuple[float, float, float]] | None = None,
            affected: dict[str, int] | None = None) -> list[tuple[float, can.Message]]:
    """Run the rig's port for ``seconds`` of 5 ms ticks on a virtual bus; return what a
    listener on the bus received, each with the tick's time.  With ``gear`` the rig is put in
    it first; ``truth`` gets each tick's (sample time, axle speed, spring angle), and
    ``affected`` the frames each fault changed."""
    from rbla_ros.can.codec import CanCodec
    from rbla_ros.can.rig_port import RigCanPort

    port = RigCanPort(CanCodec(DBC), {'interface': 'virtual', 'channel': channel},
                      rx_timeout_s=0.05)
    side = RigSide()
    if gear is not None:
        side.rig.request_gear(gear)
    port.attach_faults(FaultInjector(faults(*items, seed=seed), idle_gear=1, brake_gear=0,
                                     mechanism=True, bus=True))
    got: list[tuple[float, can.Message]] = []
    with can.Bus(interface='virtual', channel=channel, receive_own_messages=False) as ear:
        for i in range(int(seconds / 0.005)):
            side.t = i * 0.005
            port.poll(side, side.t)
            for _ in range(5):
                side.rig.step(0.001)
            port.send_state(side, side.t)
            if truth is not None:
                state, _ = side.rig_sample()
                truth.append((side.t, state.axle_speed, state.spring_angle))  # type: ignore[attr-defined]
            while (m := ear.recv(timeout=0.0)) is not None:
                got.append((side.t, m))
        if affected is not None and port.faults is not None:
            affected.update(port.faults.affected)
        port.close()
    return got


DB = cantools.database.load_file(str(DBC))
BASE = {'RigStateA': 16, 'RigStateB': 32, 'RigStateC': 48, 'RigStateD': 96, 'GearStatus': 80}


def named(got: list[tuple[float, can.Message]], name: str) -> list[tuple[float, can.Message]]:
    frame_id = DB.get_message_by_name(name).frame_id
    return [(t, m) for t, m in got if m.arbitration_id == frame_id]


def crc_ok(m: can.Message) -> bool:
    name = DB.get_message_by_frame_id(m.arbitration_id).name
    return bool(check_profile2_crc(bytes(m.data), (BASE[name] + (m.data[1] & 0x0F)) % 256))


def in_window(got: list[tuple[float, can.Message]], lo: float,
              hi: float) -> list[tuple[float, can.Message]]:
    return [(t, m) for t, m in got if lo <= t < hi]


def hit_by_draws(healthy: list[tuple[float, can.Message]], kind: str, index: int, lo: float,
                 hi: float, probability: float, seed: int = 0) -> list[bool]:
    """Which frames of a healthy run's bus sequence one fault hits, by drawing its generator.

    The fault sees the same frames in the same order as the healthy run's listener heard them
    (nothing it does changes the rig).  Its generator is ``random.Random(seed * 1000003 +
    index)`` (``FaultSpec.rng``), and per frame in its window [lo, hi) it draws, as
    docs/faults.md describes the kinds:

    * frame_loss (no bursts): one draw against the burst rate, then one against the
      probability; lost when that second draw is below it;
    * bad_crc: only a frame with an E2E CRC draws; below the probability it is hit, and its
      payload after the CRC and counter bytes is replaced by one ``getrandbits(8)`` a byte;
    * duplicate: every frame draws; below the probability a copy follows, and for a frame
      with a CRC the copy takes another moment's values: one ``choice`` among the earlier
      frames of its identifier (the last 16, less the nearest 2) whose values differ from its
      own, or, with none such, random bytes as bad_crc's;
    * reorder: a frame draws only while none is held; below the probability it is held, and
      goes out after the next frame (with another moment's values, drawn as duplicate's, if
      that frame has its identifier).
    """
    import random

    from rbla_ros.can.codec import CanCodec

    codec = CanCodec(DBC)
    rng = random.Random(seed * 1_000_003 + index)
    past: dict[int, list[bytes]] = {}
    hits: list[bool] = []
    held: tuple[int, bytes] | None = None

    def other_moment(frame_id: int, data: bytes) -> None:
        if not codec.protected(DB.get_message_by_frame_id(frame_id).name):
            return
        mine = past.get(frame_id, [])[-16:]
        earlier = [d for d in mine[:max(len(mine) - 2, 0)] if d[2:] != data[2:]]
        if earlier:
            rng.choice(earlier)
        else:
            for _ in range(len(data) - 2):
                rng.getrandbits(8)

    for t, m in healthy:
        hit, data = False, bytes(m.data)
        mine = past.setdefault(m.arbitration_id, [])
        if kind == 'reorder' and held is not None:
            if lo <= t < hi and held[0] == m.arbitration_id:
                other_moment(*held)
            held = None
        elif lo <= t < hi:
            name = DB.get_message_by_frame_id(m.arbitration_id).name
            if kind == 'reorder':
                hit = rng.random() < probability
                held = (m.arbitration_id, data) if hit else None
            elif kind == 'frame_loss':
                rng.random()  # the burst's draw (rate 0: never)
                hit = rng.random() < probability
            elif kind == 'bad_crc' and codec.protected(name):
                hit = rng.random() < probability
                for _ in range(len(data) - 2 if hit else 0):
                    rng.getrandbits(8)
            elif kind == 'duplicate':
                hit = rng.random() < probability
                if hit:
                    other_moment(m.arbitration_id, data)
        mine.append(data)
        hits.append(hit)
    return hits


def test_bus_loss_and_bursts_are_seen_by_a_listener() -> None:
    """Exactly the RigStateA frames that the fault's own draws say are lost (derived over the
    healthy run's bus sequence, hit_by_draws), none outside its window."""
    healthy = bus_run([], channel='loss0')
    hits = hit_by_draws(healthy, 'frame_loss', 0, 1.0, 2.0, 0.3)
    a_id = DB.get_message_by_name('RigStateA').frame_id
    lost = sum(h for h, (_, m) in zip(hits, healthy, strict=True) if m.arbitration_id == a_id)
    got = named(bus_run([{'kind': 'frame_loss', 'start_s': 1.0, 'duration_s': 1.0,
                          'probability': 0.3}], channel='loss'), 'RigStateA')
    assert len(in_window(got, 0.0, 1.0)) == 200
    assert len(in_window(got, 1.0, 2.0)) == 200 - lost
    # The draws are not degenerate: 200 frames lost with p = 0.3, 60 +- 4 sd (6.5).
    assert abs(lost - 60) < 26, lost
    burst = named(bus_run([{'kind': 'frame_loss', 'start_s': 1.0, 'duration_s': 1.0,
                            'burst_rate': 0.02, 'burst_frames': 40}], channel='burst'),
                  'RigStateA')
    ticks = sorted({round(t / 0.005) for t, _ in in_window(burst, 1.0, 2.0)})
    gaps = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
    # 40 frames of the 1800 a second (A-D, GearStatus, heartbeat) make a burst of about 9 ticks.
    assert max(gaps) >= 8, gaps


def test_delay_duplicates_and_reordering_are_seen_by_a_listener() -> None:
    got = named(bus_run([{'kind': 'delay', 'start_s': 0.5, 'duration_s': 0.5,
                          'delay_s': 0.02}], channel='delay'), 'RigStateD')
    for t, m in in_window(got, 0.52, 0.99):
        sent = DB.decode_message(m.arbitration_id, m.data)['SampleTimeUs'] * 1e-6
        assert t - sent == pytest.approx(0.02, abs=0.0051)  # released on the first tick due
    dup = named(bus_run([{'kind': 'duplicate', 'start_s': 0.5, 'duration_s': 1.0,
                          'probability': 0.2}], channel='dup'), 'RigStateA')
    # A duplicate repeats the counter, with a valid CRC and another moment's values; exactly
    # the A frames the fault's draws hit (hit_by_draws over the healthy run's sequence).
    twice = [(a, b) for (_, a), (_, b) in zip(dup, dup[1:], strict=False)
             if a.data[1] == b.data[1]]
    healthy = bus_run([], channel='dup0')
    hits = hit_by_draws(healthy, 'duplicate', 0, 0.5, 1.5, 0.2)
    a_id = DB.get_message_by_name('RigStateA').frame_id
    assert len(twice) == sum(h for h, (_, m) in zip(hits, healthy, strict=True)
                             if m.arbitration_id == a_id)
    assert 20 < len(twice) < 60  # 200 frames x 0.2 = 40 +- 4 sd (5.7): the draws are sane
    assert all(crc_ok(b) and b.data[2:] != a.data[2:] for a, b in twice)
    re = bus_run([{'kind': 'reorder', 'start_s': 0.5, 'duration_s': 1.0,
                   'probability': 0.2}], channel='reorder')
    # The frames of one sample go out A, B, C, D; a held frame comes after the next one.  The
    # order a listener hears is the healthy run's, with each frame the fault's draws hold
    # (hit_by_draws) put after the one that follows it.
    def state_order(ids: list[int]) -> list[int]:
        return [i for i in ids if 256 <= i <= 259]

    healthy = bus_run([], channel='reorder0')
    hits = hit_by_draws(healthy, 'reorder', 0, 0.5, 1.5, 0.2)
    derived: list[int] = []
    held: int | None = None
    for hit, (_, m) in zip(hits, healthy, strict=True):
        if held is not None:
            derived += [m.arbitration_id, held]
            held = None
        elif hit:
            held = m.arbitration_id
        else:
            derived.append(m.arbitration_id)
    order = state_order([m.arbitration_id for _, m in re])
    assert order == state_order(derived)
    swapped = sum(1 for a, b in zip(order, order[1:], strict=False) if b == a - 1)
    assert swapped > 40  # 800 state frames x 0.2 = 160 held, most of them swapped back


def test_bad_crc_counter_jumps_silence_bus_off_and_a_babbler_are_seen_by_a_listener() -> None:
    got = bus_run([{'kind': 'bad_crc', 'start_s': 0.2, 'duration_s': 0.4, 'probability': 0.5},
                   {'kind': 'counter_jump', 'start_s': 0.6, 'duration_s': 0.4,
                    'probability': 0.5, 'jump': 3},
                   {'kind': 'heartbeat_silence', 'start_s': 1.0, 'duration_s': 0.4},
                   {'kind': 'bus_off', 'start_s': 1.4, 'duration_s': 0.2},
                   {'kind': 'babbler', 'start_s': 1.7, 'duration_s': 0.2, 'rate_hz': 1000,
                    'frame_id': 1, 'starve': 0.0}], channel='mixed', seconds=2.0)
    a = named(got, 'RigStateA')
    bad = [m for _, m in in_window(a, 0.2, 0.6) if not crc_ok(m)]
    # Exactly the A frames the bad_crc fault's draws hit (hit_by_draws over the healthy run;
    # the counter jump from 0.6 s has a generator of its own): 80 A frames x 0.5, about 40.
    healthy = bus_run([], channel='mixed0', seconds=0.6)
    hits = hit_by_draws(healthy, 'bad_crc', 0, 0.2, 0.6, 0.5)
    a_id = DB.get_message_by_name('RigStateA').frame_id
    assert len(bad) == sum(h for h, (_, m) in zip(hits, healthy, strict=True)
                           if m.arbitration_id == a_id)
    assert 20 < len(bad) < 60
    # A bad CRC is a corrupted payload under the old CRC, not a flipped CRC over true values:
    # the spin-up's true axle speed is 12.57 rad/s (1257 steps), the corrupted ones are not.
    speeds = [DB.decode_message(m.arbitration_id, m.data, scaling=True)['AxleSpeed']
              for m in bad]
    assert sum(abs(v - 4 * math.pi) > 0.05 for v in speeds) > 0.9 * len(bad)
    assert all(crc_ok(m) for _, m in in_window(a, 0.0, 0.2) + in_window(a, 0.6, 1.4))
    jumps = [b[1].data[1] - a_[1].data[1] for a_, b in zip(in_window(a, 0.6, 1.0),
                                                          in_window(a, 0.6, 1.0)[1:],
                                                          strict=False)]
    assert any(j % 16 not in (0, 1) for j in jumps)  # valid CRC, jumped counter
    beats = named(got, 'RigHeartbeat')
    assert in_window(beats, 0.0, 1.0) and not in_window(beats, 1.0, 1.4)
    assert in_window(a, 1.0, 1.4)  # the state frames keep coming
    assert not in_window(got, 1.4, 1.6)
    babble = [m for _, m in in_window(got, 1.7, 1.9) if m.arbitration_id == 1]
    # 40 ticks at 1 kHz: one frame at the first tick, then the 5 that fell due at each later one.
    assert len(babble) == 1 + 39 * 5


def test_the_same_seed_gives_the_same_frames() -> None:
    item = {'kind': 'bad_crc', 'start_s': 0.0, 'duration_s': 1.0, 'probability': 0.5}
    first = [bytes(m.data) for _, m in bus_run([item], channel='s1', seed=3, seconds=1.0)]
    again = [bytes(m.data) for _, m in bus_run([item], channel='s2', seed=3, seconds=1.0)]
    other = [bytes(m.data) for _, m in bus_run([item], channel='s3', seed=4, seconds=1.0)]
    assert first == again and first != other


def test_the_fault_file_of_a_scenario_is_read(tmp_path: Path) -> None:
    path = tmp_path / 'f.yaml'
    path.write_text('seed: 5\nfaults:\n  - {kind: slip, start_s: 1}\n', encoding='utf-8')
    schedule = FaultSchedule.from_file(path)
    assert schedule.seed == 5 and schedule.faults[0].label == 'f0 slip'
    with pytest.raises(ConfigError, match='fault_file'):
        FaultSchedule.from_file(tmp_path / 'missing.yaml')


# -- the checks against a bridge that forwards what it should drop -------------------------------

def _truth_and_frames(items: list[dict[str, object]], channel: str,
                      seconds: float = 2.0) -> tuple[list[tuple[float, float, float]],
                                                     list[tuple[float, can.Message]],
                                                     dict[str, int]]:
    """The rig braking (the spring winds 3.9 mrad a tick, 19.6 DBC steps) through its port
    with ``items``: the truth at every tick (sample time, axle speed, spring angle), what a
    listener heard, and the frames each fault changed."""
    truth: list[tuple[float, float, float]] = []
    affected: dict[str, int] = {}
    got = bus_run(items, channel=channel, seed=7, seconds=seconds, gear=0, truth=truth,
                  affected=affected)
    return truth, got, affected


def _bridge(got: list[tuple[float, can.Message]], *, accept_all: bool) -> tuple[
        list[tuple[float, float, float]], dict[str, int]]:
    """What a controller-side receiver publishes: the project's link (CRC, counter and DLC
    checks), or one that decodes every frame as it comes (``accept_all``)."""
    from rbla_ros.can.codec import CanCodec, STATE_FRAMES, StateAssembler
    from rbla_ros.can.link import CanLink

    link = CanLink(CanCodec(DBC), 'controller', rx_timeout_s=0.05)
    naive = StateAssembler()
    out = []
    for t, m in got:
        if accept_all:
            msg = DB.get_message_by_frame_id(m.arbitration_id)
            if msg.name not in STATE_FRAMES:
                continue
            state = naive.add(msg.name, DB.decode_message(m.arbitration_id, bytes(m.data),
                                                          decode_choices=False))
        else:
            r = link.receive(m.arbitration_id, bytes(m.data), t)
            state = (link.assembler.add(r.name, r.values)
                     if r is not None and r.name in STATE_FRAMES else None)
        if state is not None:
            out.append((state.sample_time_us * 1e-6, state.axle_speed, state.spring_angle))
    return out, dict(link.counts)


@pytest.mark.parametrize(('items', 'counted'), [
    ([{'kind': 'bad_crc', 'start_s': 0.5, 'duration_s': 0.5, 'probability': 0.3},
      {'kind': 'counter_jump', 'start_s': 1.0, 'duration_s': 0.5, 'probability': 0.3}],
     [('crc', 'bad_crc'), ('counter', 'counter_jump')]),
    ([{'kind': 'duplicate', 'start_s': 0.5, 'duration_s': 0.4, 'probability': 0.2},
      {'kind': 'reorder', 'start_s': 1.0, 'duration_s': 0.4, 'probability': 0.2},
      {'kind': 'delay', 'start_s': 1.5, 'duration_s': 0.4, 'delay_s': 0.01,
       'jitter_s': 0.012}],
     [('counter', 'duplicate')])], ids=['crc_counter', 'duplicate_reorder_delay'])
def test_the_bus_checks_fail_on_a_bridge_that_forwards_what_it_should_drop(
        items: list[dict[str, object]], counted: list[tuple[str, str]]) -> None:
    """The bus faults' frames carry values no true sample had at their time: a receiver that
    forwarded them publishes samples the rig never sent then, and ``never_acted_on`` and
    ``frames_counted`` fail on it (even with the drop counts of the real receiver, so that
    only "none reached the controller" can fail).  The project's receiver drops them, and
    both checks pass on what it publishes."""
    import numpy as np

    from rbla_ros.scenario.checks import CheckContext, frames_counted, never_acted_on
    from rbla_ros.scenario.recording import DiagnosticRecord, FaultWindow, Recording, Series
    from rbla_ros.scenario.scenario import CheckSpec

    channel = f'forward_{len(items)}'
    truth, got, affected = _truth_and_frames(items, channel)
    specs = parse_faults(items)
    windows = [FaultWindow(s.label, s.kind, s.fault_class, s.start_s, s.end_s,
                           affected[s.label]) for s in specs]
    assert all(w.affected > 0 for w in windows), windows
    ctx = CheckContext(model='rig', idle_gear=1, limit_rad=4.9, sample_period_s=0.005)

    def series(rows: list[tuple[float, float, float]]) -> Series:
        t, w, th = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
        return Series(t=t, axle_speed=w, spring_angle=th)

    _, real_counts = _bridge(got, accept_all=False)
    for accept_all in (False, True):
        published, _ = _bridge(got, accept_all=accept_all)
        rec = Recording(truth=series(truth), measured=series(published), faults=windows,
                        diagnostics=[DiagnosticRecord(2.0, 'can_bridge', 0, 'ok',
                                                      {k: str(v) for k, v in
                                                       real_counts.items()})])
        results = [never_acted_on(rec, ctx, CheckSpec('never_acted_on'))]
        for kind, fault in counted:
            results.append(frames_counted(rec, ctx, CheckSpec(
                'frames_counted', {'kind': kind, 'faults': [fault], 'min_fraction': 0.9})))
        verdicts = [r.passed for r in results]
        assert verdicts == [not accept_all] * len(results), (accept_all, results)


@pytest.mark.parametrize('kind', ['frame_loss', 'duplicate', 'bad_crc'])
@pytest.mark.parametrize('probability', [0.3, 0.2])
def test_a_fixed_seed_gives_exactly_the_counts_its_own_draws_say(kind: str,
                                                                 probability: float) -> None:
    """200 RigStateA frames through one fault, seed 11.  The expected count is derived here by
    drawing the fault's own generator (``FaultSpec.rng``: seed * 1000003 + index) in the order
    the code draws, not bounded by a spread: a rate of 0.2 where 0.3 was asked gives another
    count, and the test says so.

    * frame_loss: per frame a draw for a burst (rate 0: never), then one against the
      probability; lost when that draw is below it.
    * duplicate: one draw; below the probability, a second frame follows (drawing from the
      same generator to pick another moment's values: one ``choice`` among the frames 3 to
      16 back, once 3 are past).
    * bad_crc: one draw; below it, 6 random payload bytes (``getrandbits(8)`` each).
    """
    import random

    from rbla_ros.can.codec import CanCodec
    from rbla_ros.faults.bus import BusFaults, BusFrame

    codec = CanCodec(DBC)
    item = {'kind': kind, 'start_s': 0.0, 'duration_s': 10.0, 'probability': probability}
    schedule = faults(item, seed=11)
    bus = BusFaults(schedule.faults, 11, protected=codec.protected,
                    reencode=lambda f, c: BusFrame(f.name, f.frame_id,
                                                   codec.with_counter(f.name, f.data, c)))
    sent = []
    for i in range(200):
        frame = codec.encode('RigStateA', {'AxleSpeed': 0.01 * i, 'SpringAngle': 0.0,
                                           'AxleTorque': 0.0}, i % 16)
        sent += bus.send(0.001 * i, 0.001 * i, BusFrame('RigStateA', frame.frame_id, frame.data))
    rng = random.Random(11 * 1_000_003 + 0)
    expected = 0
    for i in range(200):
        if kind == 'frame_loss':
            rng.random()  # the burst's draw
            expected += rng.random() < probability
        elif rng.random() < probability:
            expected += 1
            if kind == 'bad_crc':
                for _ in range(6):
                    rng.getrandbits(8)
            elif i >= 3:
                # Another moment: one of the frames 3 or more back of the last 16 kept.
                rng.choice(range(min(i, 16) - 2))
    assert bus.affected[schedule.faults[0].label] == expected
    if kind == 'frame_loss':
        assert len(sent) == 200 - expected
    elif kind == 'duplicate':
        assert len(sent) == 200 + expected
    assert 0.5 * 200 * probability < expected < 1.5 * 200 * probability
