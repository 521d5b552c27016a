"""The pure timing core: deadline schedule, staleness watchdog, turn counter, RT fallback.

Every clock here is a fake one: plain integers of nanoseconds chosen in the test.
"""

from __future__ import annotations

import gc
import math
import os
from pathlib import Path
import struct

from conftest import ROOT
import pytest

from rbla_ros.can.codec import CanCodec, RigState, split_turns, StateAssembler
from rbla_ros.can.link import CanLink
from rbla_ros.control.policy import Mode, ModePolicy, PolicyConfig, PolicyInput, Reason
from rbla_ros.control.realtime import CPU_LATENCY_DEVICE, hold_cpu_latency, relinquish, request
from rbla_ros.control.timing import (
    BlockedCalls,
    DeadlineSchedule,
    PeriodHistogram,
    SpinMargin,
    wait_until,
)
from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken
from rbla_ros.errors import ConfigError

MS = 1_000_000


def test_schedule_on_time_runs_one_period_per_wake_up() -> None:
    s = DeadlineSchedule(5 * MS, max_catchup=4, start_ns=0)
    for k in range(1, 11):
        tick = s.due(k * 5 * MS + 20_000)  # 20 us late each time: within the period
        assert (tick.run, tick.missed, tick.skipped) == (1, 0, 0)
    assert s.deadline_ns == 55 * MS  # on the grid, no drift from the 20 us
    assert (s.overrun_ticks, s.missed_deadlines, s.skipped_ticks) == (0, 0, 0)
    assert s.histogram.total == 9 and s.histogram.worst_ns == 0


def test_schedule_late_wake_up_catches_up_then_skips() -> None:
    """Waking 7.5 periods late: 8 periods fell due (the one waited for and 7 missed); with a
    catch-up limit of 4, 4 run and 4 are skipped, and the next deadline is the 9th."""
    s = DeadlineSchedule(5 * MS, max_catchup=4, start_ns=0)
    tick = s.due(5 * MS + 37_500_000)
    assert (tick.run, tick.missed, tick.skipped) == (4, 7, 4)
    assert s.deadline_ns == 45 * MS
    assert (s.overrun_ticks, s.missed_deadlines, s.skipped_ticks) == (1, 7, 4)


def test_a_slow_publish_is_the_middlewares_only_if_the_collector_does_not_explain_it() -> None:
    """5 ms threshold.  Calls of 50 us are not slow; a 330 ms call with no collection in it is a
    middleware stall; a 12 ms call with 9 ms of collection in it is slowed by the collector
    (3 ms left, under 5 ms), and one with 6 ms of collection (6 ms left) is a stall; exactly
    5 ms is not over it.  The worst is the longest time less the collector's: 330 ms.  A timed
    call runs once and reads the collector's total before and after it."""
    ms = 1_000_000
    calls = BlockedCalls(slow_ns=5 * ms)
    calls.add(50_000)
    calls.add(330 * ms)
    calls.add(12 * ms, 9 * ms)
    calls.add(12 * ms, 6 * ms)
    calls.add(5 * ms)
    assert (calls.slow_calls, calls.stalls, calls.gc_slowed) == (3, 2, 1)
    assert calls.worst_ns == 330 * ms
    gc_total = iter([100 * ms, 108 * ms])  # a collection of 8 ms inside the call
    clock = iter([0, 10 * ms])  # the call takes 10 ms
    timed = BlockedCalls(slow_ns=5 * ms, gc_total_ns=lambda: next(gc_total),
                         now_ns=lambda: next(clock))
    sent: list[str] = []
    timed.call(sent.append, 'sample')
    assert sent == ['sample'] and timed.slow_calls == 1
    assert (timed.stalls, timed.gc_slowed) == (0, 1)  # 10 ms less 8 ms of collection
    # The process's collector counts its pauses: a real collection adds to the total.
    from rbla_ros.control.realtime import GC
    before = GC.total_ns
    gc.collect()
    assert GC.total_ns > before


def test_histogram_quantiles() -> None:
    """99 intervals 3 us off and one 900 us off: p50 3 us, p99 3 us, max 900 us."""
    h = PeriodHistogram()
    for _ in range(99):
        h.add(3_000)
    h.add(900_000)
    assert h.summary() == (3.0, 3.0, 900.0, 100)


def test_wait_until_sleeps_to_the_margin_then_spins() -> None:
    now = [0]
    slept: list[float] = []

    def clock() -> int:
        now[0] += 10_000  # each reading advances 10 us
        return now[0]

    def sleep(seconds: float) -> None:
        slept.append(seconds)
        now[0] += int(seconds * 1e9)

    woke = wait_until(1 * MS, spin_margin_ns=200_000, now_ns=clock, sleep=sleep)
    assert slept == [pytest.approx((1 * MS - 10_000 - 200_000) * 1e-9)]
    assert 1 * MS <= woke < 1 * MS + 10_000


def test_watchdog_stale_stream() -> None:
    """Samples every 5 ms, then none: 20 ms after the last stamp with an empty queue the
    stream is stale (timeout 15 ms), counted once however often it is evaluated."""
    w = StalenessWatchdog(0.015)
    for k in range(5):
        t = k * 5 * MS
        assert w.evaluate(t + 300_000, t + 300_000, [Taken(t, t + 200_000)]) is Staleness.FRESH
    last = 20 * MS
    assert w.evaluate(last + 15 * MS, 0, []) is Staleness.FRESH  # exactly the timeout: fresh
    assert w.evaluate(last + 20 * MS, 0, []) is Staleness.STALE_STREAM
    assert w.evaluate(last + 35 * MS, 0, []) is Staleness.STALE_STREAM
    assert (w.stale_streams, w.own_overruns, w.backlogs) == (1, 0, 0)
    # Where the time went: the last sample (stamp 20 ms) was delivered at 20.2 ms and taken at
    # 20.3 ms; at 55 ms it is 35 ms old and was taken 34.7 ms ago.
    assert w.describe(last + 35 * MS, last + 35 * MS) == (
        'newest sample 35.0 ms old, delivered 0.2 ms after its stamp and taken 0.1 ms later, '
        '34.7 ms ago')
    assert StalenessWatchdog(0.015).describe(0, 0) == 'no sample yet'
    assert w.longest_gap_ns == 5 * MS  # no sample has ended the silence yet
    # The stream comes back at 90 ms: its longest silence is 90 - 20 ms; an older stamp
    # (a re-ordered sample) is no step; after reset() a new run's first sample is none either.
    w.evaluate(90 * MS, 0, [Taken(90 * MS), Taken(60 * MS)])
    assert w.longest_gap_ns == 70 * MS
    w.reset()
    w.evaluate(500 * MS, 0, [Taken(500 * MS)])
    assert w.longest_gap_ns == 70 * MS
    # In sim time the stamps are on another clock than the delivery (here 1e6 s apart): only
    # the wait in the queue is said, 5 ms from delivery (wall 1000 s + 1 ms) to the take.
    sim = StalenessWatchdog(0.015)
    wall = 1_000 * 1_000_000_000
    sim.evaluate(10 * MS, wall + 6 * MS, [Taken(10 * MS, wall + MS)])
    assert sim.describe(30 * MS, wall + 26 * MS) == (
        'newest sample 20.0 ms old, taken 5.0 ms after its delivery, 20.0 ms ago')


def test_watchdog_own_overrun() -> None:
    """The consumer sleeps for 40 ms while samples keep arriving every 5 ms: when it wakes,
    the oldest waited 40 - 0.2 ms in its queue, more than the timeout: its own overrun, even
    though the newest sample is fresh."""
    w = StalenessWatchdog(0.015)
    taken = [Taken(k * 5 * MS, k * 5 * MS + 200_000) for k in range(9)]
    wake = 40 * MS + 300_000
    assert w.evaluate(wake, wake, taken) is Staleness.OWN_OVERRUN
    assert (w.stale_streams, w.own_overruns, w.backlogs) == (0, 1, 0)


def test_watchdog_own_overrun_without_the_woken_samples_delivery_time() -> None:
    """mode_controller's EventsExecutor hands over the sample that wakes it without its message
    info (its delivery time 0 here); the drain takes the rest with theirs.

    The consumer sleeps 40 ms while samples arrive every 5 ms, as above.  The woken sample
    (stamp 0) is the oldest and is not measured; the next one (stamp 5 ms, delivered 5.2 ms)
    waited 40.3 - 5.2 = 35.1 ms > 15 ms: still its own overrun.  The cost: an overrun less
    than one sample period past the timeout can go unseen.  Woken at 19.3 ms the oldest waited
    19.1 ms, but the next one only 14.1 ms: fresh; woken at 20.3 ms the next waited 15.1 ms:
    seen.  A lone on-time sample without its delivery time is fresh.
    """
    w = StalenessWatchdog(0.015)
    taken = [Taken(0)] + [Taken(k * 5 * MS, k * 5 * MS + 200_000) for k in range(1, 9)]
    wake = 40 * MS + 300_000
    assert w.evaluate(wake, wake, taken) is Staleness.OWN_OVERRUN
    assert (w.stale_streams, w.own_overruns) == (0, 1)
    for wake, verdict in ((19 * MS + 300_000, Staleness.FRESH),
                          (20 * MS + 300_000, Staleness.OWN_OVERRUN)):
        w = StalenessWatchdog(0.015)
        queued = [Taken(0)] + [Taken(k * 5 * MS, k * 5 * MS + 200_000)
                               for k in range(1, 5) if k * 5 * MS < wake]
        assert w.evaluate(wake, wake, queued) is verdict, wake
    w = StalenessWatchdog(0.015)
    assert w.evaluate(300_000, 300_000, [Taken(0)]) is Staleness.FRESH
    assert (w.stale_streams, w.own_overruns, w.worst_queue_wait_ns) == (0, 0, 0)


def test_watchdog_drained_backlog_is_not_a_fault() -> None:
    """Woken 9 ms late with two samples queued, both received 0.2 ms after their stamps: each
    waited at most 9 ms < 15 ms, so fresh, and counted as one backlog of one extra sample."""
    w = StalenessWatchdog(0.015)
    taken = [Taken(0, 200_000), Taken(5 * MS, 5 * MS + 200_000)]
    assert w.evaluate(9 * MS + 200_000, 9 * MS + 200_000, taken) is Staleness.FRESH
    assert (w.stale_streams, w.own_overruns, w.backlogs, w.backlog_samples) == (0, 0, 1, 1)


def test_policy_idles_on_own_overrun() -> None:
    policy = ModePolicy(PolicyConfig(spring_angle_max_rad=4.8, min_dwell_s=0.0))
    base = {'demand': -2.0, 'spring_angle_rad': 1.0, 'axle_speed_rad_s': 12.0,
            'sample_time_ns': 0}
    assert policy.decide(PolicyInput(now_ns=1000, **base)).mode is Mode.BRAKE
    late = policy.decide(PolicyInput(now_ns=2000, overrun=True, **base))
    assert (late.mode, late.reason) == (Mode.IDLE, Reason.OVERRUN)


@pytest.mark.parametrize('angle', [0.0, 1.0, -0.3, 2 * math.pi - 1e-6, 8388.0, 1e5, -1e5])
def test_split_turns_round_trip(angle: float) -> None:
    parts = split_turns(angle)
    assert 0 <= parts['AxleTurns'] < 65536 and 0.0 <= parts['AxleTurnAngle'] < 6.5536
    turns = parts['AxleTurns'] - 65536 if parts['AxleTurns'] >= 32768 else parts['AxleTurns']
    assert 2 * math.pi * turns + parts['AxleTurnAngle'] == pytest.approx(angle, abs=1e-9)


def test_axle_angle_past_the_old_range_keeps_its_frames() -> None:
    """2 rev/s for 12 minutes is 1440 turns = 9048 rad, past the old 24-bit signal's 8388.6 rad.
    Every sample still encodes (no 'range' drop), and the receiver's unwrapped angle follows
    the true one to the signal's 0.1 mrad.  Then on, 100 turns a sample (a step the counter
    still unwraps: less than half its 65536), past 70000 turns: across the counter's wrap."""
    codec = CanCodec(ROOT / 'config' / 'rbla_rig.dbc')
    rig, controller = (CanLink(codec, side, rx_timeout_s=1.0) for side in ('rig', 'controller'))
    assembler = StateAssembler()
    slow = [i * 0.5 for i in range(18200)]
    fast = [slow[-1] + i * 200 * math.pi + 0.25 for i in range(1, 700)]
    assert fast[-1] > 70000 * 2 * math.pi
    for angle in slow + fast:
        state = RigState(12.56, 1.0, 0.1, angle, 1.0, 0.1, 0.0, 0.0, 0)
        frames = rig.encode_state(state)
        assert len(frames) == 4
        got = None
        for f in frames:
            received = controller.receive(f.frame_id, f.data, 0.0)
            assert received is not None
            got = assembler.add(received.name, received.values) or got
        assert got is not None and got.axle_angle == pytest.approx(angle, abs=1.5e-4)
    assert rig.counts['range'] == 0 and controller.dropped == 0


def test_realtime_request_reports_what_it_got() -> None:
    """Asking for nothing gets nothing and refuses nothing; an impossible CPU is refused and
    named, and the process keeps its CPUs."""
    grant = request(0, lock_memory=False, whole_process=False)
    assert (grant.priority, grant.memory_locked, grant.refused) == (0, False, ())
    bad = request(0, cpus=[4096], lock_memory=False, whole_process=False)
    assert bad.refused and 'cpu affinity [4096]' in bad.refused[0]
    assert bad.cpus == grant.cpus


def test_a_real_time_thread_ends_at_normal_priority() -> None:
    """What request() gave a thread, relinquish() takes back: the thread that asked for
    SCHED_FIFO 5 is at SCHED_OTHER after it, so its process's teardown waits behind the tasks it
    would otherwise starve.  (Without the right to real-time scheduling there is nothing to
    take back, and the test says so.)"""
    import threading

    seen: list[object] = []

    def body() -> None:
        grant = request(5, lock_memory=False, whole_process=False)
        seen.append(grant.priority)
        seen.append(os.sched_getscheduler(0))
        relinquish(unlock_memory=False)
        seen.append(os.sched_getscheduler(0))

    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    if seen[0] == 0:
        pytest.skip('no right to SCHED_FIFO here')
    assert seen[1:] == [os.SCHED_FIFO, os.SCHED_OTHER]


def test_a_cpu_latency_request_writes_the_bound_and_holds_it(tmp_path: Path) -> None:
    """The PM QoS device takes the bound as one native 32-bit integer and keeps the request
    while the file is open; a device that cannot be opened is named with the reason, and
    asking nothing (-1) opens nothing."""
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    assert hold_cpu_latency(0, str(device)) is None
    assert device.read_bytes() == struct.pack('=i', 0)
    assert hold_cpu_latency(25, str(tmp_path / 'missing')) == (
        f'cpu latency 25 us: {tmp_path / "missing"}: No such file or directory')
    with pytest.raises(ValueError, match='-3 us'):
        hold_cpu_latency(-3, str(device))
    grant = request(0, lock_memory=False, whole_process=False)  # cpu_latency_us -1: none
    assert grant.cpu_latency_us is None and 'cpu latency' not in grant.describe()
    if os.access(CPU_LATENCY_DEVICE, os.W_OK):  # root: the real device takes it
        held = request(0, lock_memory=False, whole_process=False, cpu_latency_us=0)
        assert held.cpu_latency_us == 0 and held.describe().endswith('cpu latency <= 0 us')


def test_dbc_bus_load_is_within_30_percent_at_500_kbit() -> None:
    """Worst-case bit count of a classical base frame with n data bytes: 34 + 8n bits are
    stuffed (SOF, ID, RTR, IDE, r0, DLC, data, CRC), at worst one stuff bit per 4 after the
    first, plus 13 unstuffed (CRC and ACK delimiters, ACK, EOF, 3 bits of interframe space):
    135 bits for 8 bytes, 75 for 2.  With each frame at its GenMsgCycleTime (GearCommand and
    GearStatus at their 10 ms cycle; the on-change sends are rare) the DBC's load at
    500 kbit/s is 800 x 135 + 200 x 135 + 20 x 75 = 136.5 kbit/s, 27.3%."""
    codec = CanCodec(ROOT / 'config' / 'rbla_rig.dbc')

    def bits(n_bytes: int) -> int:
        stuffed = 34 + 8 * n_bytes
        return stuffed + (stuffed - 1) // 4 + 13

    assert (bits(8), bits(2)) == (135, 75)
    load = sum(bits(m.length) / codec.cycle_time_s(m.name) for m in codec.db.messages)
    assert load == pytest.approx(800 * 135 + 200 * 135 + 20 * 75)
    assert load / 500_000 <= 0.30


@pytest.mark.parametrize('lost', ['state', 'demand'])
def test_stamp_pairing_in_either_order_and_a_loss_costs_one_step(lost: str) -> None:
    """Steps 1..6 at 10 ms; one half of step 3 is lost, and samples and demands arrive in
    alternating orders.  Every other step pairs with its own demand (the value is the step
    number); step 3's other half is dropped once step 4 completes, and counted."""
    from rbla_ros.control.lockstep import StampPairer

    pairer: StampPairer[str] = StampPairer(capacity=8)
    done = []
    for k in range(1, 7):
        stamp = k * 10 * MS
        halves = [('state', f's{k}'), ('demand', float(k))]
        if k == 3:
            halves = [h for h in halves if h[0] != lost]
        elif k % 2:
            halves.reverse()
        for kind, value in halves:
            got = (pairer.add_state(stamp, str(value)) if kind == 'state'
                   else pairer.add_demand(stamp, float(value)))
            done += [(p.stamp_ns // (10 * MS), p.state, p.demand) for p in got]
    assert done == [(k, f's{k}', float(k)) for k in (1, 2, 4, 5, 6)]
    assert (pairer.unpaired, pairer.pending, pairer.overflow) == (1, 0, 0)


def test_stamp_pairing_is_bounded() -> None:
    from rbla_ros.control.lockstep import StampPairer

    pairer: StampPairer[int] = StampPairer(capacity=4)
    for k in range(10):
        assert pairer.add_state(k, k) == []
    assert (pairer.pending, pairer.overflow) == (4, 6)
    assert [p.state for p in pairer.add_demand(9, 0.5)] == [9]
    assert pairer.pending == 0 and pairer.unpaired == 3


def test_host_steal_reads_proc_stat(tmp_path: Path) -> None:
    """A /proc/stat with known fields (user nice system idle iowait irq softirq steal ...):
    the aggregate line's steal is 123 ticks, CPU 0's 100 and CPU 1's 23.  At CLK_TCK 100 a
    tick is 10 ms: 1.23 s in all, 1.0 s and 0.23 s per CPU.  A file without a cpu line, or
    none at all, reads as no steal."""
    from rbla_ros.control.realtime import host_steal_ns, steal_by_cpu

    assert os.sysconf('SC_CLK_TCK') == 100
    stat = tmp_path / 'stat'
    stat.write_text('cpu  10 0 20 300 4 0 5 123 0 0\n'
                    'cpu0 5 0 10 150 2 0 3 100 0 0\n'
                    'cpu1 5 0 10 150 2 0 2 23 0 0\n'
                    'intr 12345 0 0\nctxt 999\n', encoding='ascii')
    assert host_steal_ns(str(stat)) == 1_230_000_000
    assert steal_by_cpu(str(stat)) == {0: 1_000_000_000, 1: 230_000_000}
    stat.write_text('intr 1 2 3\n', encoding='ascii')
    assert host_steal_ns(str(stat)) == 0 and steal_by_cpu(str(stat)) == {}
    assert host_steal_ns(str(tmp_path / 'missing')) == 0


def test_stamp_anchor_moves_only_with_a_stepped_wall_clock() -> None:
    """Offsets read back to back: a late wake-up moves both clocks alike (no correction); a
    wall clock stepped by +5 ms moves the origin by exactly that, once; 0.5 ms of slew stays
    within the 1 ms slack."""
    from rbla_ros.control.timing import StampAnchor

    clock = {'wall': 1_000_000_000_000, 'mono': 5_000_000}
    anchor = StampAnchor(slack_ns=1_000_000, wall_ns=lambda: clock['wall'],
                         monotonic_ns=lambda: clock['mono'])
    assert anchor.correction_ns() == 0  # the first reading sets the offset
    clock['wall'] += 30_000_000
    clock['mono'] += 30_000_000  # 30 ms late: both moved
    assert anchor.correction_ns() == 0
    clock['wall'] += 500_000
    assert anchor.correction_ns() == 0
    clock['wall'] += 4_500_000  # now 5 ms ahead of where it was
    assert anchor.correction_ns() == 5_000_000
    assert anchor.correction_ns() == 0 and anchor.reanchors == 1


def test_follow_clock_runs_what_fell_due_and_skips_beyond_the_catch_up() -> None:
    """1 ms steps: the origin is taken at the first reading; 3 ms later 3 steps are due (one
    overrun tick); a 1 s jump with a catch-up of 100 runs 100 and skips 900, the origin moving
    forward by the 900 skipped."""
    from rbla_ros.control.timing import FollowClock

    follow = FollowClock(1_000_000, max_catchup=100)
    assert follow.due(10_000_000, 0) == 0 and follow.origin_ns == 10_000_000
    assert follow.due(11_000_000, 0) == 1
    assert follow.due(14_000_000, 1) == 3 and follow.overrun_ticks == 1
    assert follow.due(1_014_000_000, 4) == 100
    assert follow.skipped_steps == 900 and follow.origin_ns == 10_000_000 + 900_000_000
    follow.hold(2_000_000_000, 104)
    assert follow.due(2_000_500_000, 104) == 0


def test_step_sender_starts_resends_and_ignores_strays() -> None:
    """The plant's hand-shake: nothing before READY and matched writers; then one step; an
    answer with another stamp is stray; no answer within 1 s resends; a READY while a step is
    pending resends it; the right answer completes it."""
    from rbla_ros.control.lockstep import StepSender

    s = StepSender(timeout_ns=1_000_000_000)
    assert s.poll(0, matched=True, finished=False) is None  # no READY yet
    assert s.on_ready(matched=False) is False
    assert s.poll(0, matched=False, finished=False) is None  # writers not matched
    assert s.poll(0, matched=True, finished=False) == 'start'
    s.sent(0, now_ns=0)
    assert s.on_answer(10_000_000) is False and s.stray_answers == 1
    assert s.poll(999_999_999, matched=True, finished=False) is None
    assert s.poll(1_000_000_001, matched=True, finished=False) == 'resend' and s.timeouts == 1
    s.sent(0, now_ns=1_000_000_001)
    assert s.on_ready(matched=True) is True and s.ready_resends == 1
    assert s.on_answer(0) is True and s.pending_ns is None
    assert s.poll(2_000_000_000, matched=True, finished=True) is None  # the cycle is over


def test_a_stale_stream_the_host_explains_is_a_host_stall() -> None:
    """15 ms timeout, the last sample at t = 100 ms.  At 122.5 ms the stream is 22.5 ms silent:
    with 10 ms of steal since that sample, 12.5 ms of silence is left, within the timeout, so
    the host explains it (one host stall, no stale stream); with no steal it is a stale
    stream; a 2 s silence (a dead plant) with 10 ms of steal is a stale stream all the same."""
    from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken

    ms = 1_000_000
    dog = StalenessWatchdog(0.015)
    assert dog.evaluate(100 * ms, 100 * ms, [Taken(100 * ms)], steal_ns=50 * ms) is Staleness.FRESH
    assert dog.evaluate(122_500_000, 122_500_000, [], steal_ns=60 * ms) is Staleness.HOST_STALL
    assert (dog.host_stalls, dog.stale_streams) == (1, 0)
    assert dog.evaluate(200 * ms, 200 * ms, [Taken(200 * ms)], steal_ns=60 * ms) is Staleness.FRESH
    assert dog.evaluate(222_500_000, 222_500_000, [], steal_ns=60 * ms) is Staleness.STALE_STREAM
    assert dog.evaluate(300 * ms, 300 * ms, [Taken(300 * ms)], steal_ns=60 * ms) is Staleness.FRESH
    assert dog.evaluate(2_300 * ms, 2_300 * ms, [], steal_ns=70 * ms) is Staleness.STALE_STREAM
    assert (dog.host_stalls, dog.stale_streams, dog.own_overruns) == (1, 2, 0)


def test_joint_reader_finds_the_joints_and_counts_gaps() -> None:
    """Joints by name in any order; a sample without a spring, or too short, is malformed; at
    5 ms samples a 20 ms gap is 3 samples missing, a 7 ms one (under 1.5 intervals) none."""
    from rbla_ros.control.samples import JointReader

    ms = 1_000_000
    reader = JointReader()
    names = ['spring', 'axle', 'handle']
    assert reader.read(names, [4.0, 9.0, 9.0], [0.5, 12.0, 12.0], 100 * ms) == (12.0, 4.0)
    assert reader.read(names, [4.1, 9.0, 9.0], [0.5, 12.5, 12.5], 105 * ms) == (12.5, 4.1)
    assert reader.read(names, [4.2, 9.0, 9.0], [0.5, 13.0, 13.0], 125 * ms) == (13.0, 4.2)
    assert reader.missing == 3
    reader.read(names, [4.3, 9.0, 9.0], [0.5, 13.0, 13.0], 132 * ms)
    assert reader.missing == 3
    assert reader.read(['axle', 'handle'], [1.0, 1.0], [1.0, 1.0], 137 * ms) is None
    assert reader.read(names, [4.0, 9.0, 9.0], [0.5], 142 * ms) is None  # no axle speed
    assert reader.malformed == 2


def test_a_stale_stream_is_recounted_when_the_steal_shows_up_late() -> None:
    """The steal of a stolen CPU is accounted when it runs again: at the trip (115.5 ms, 15.5 ms
    of silence) the counter has not moved, so it counts as a stale stream; when the stream is
    back at 125 ms the counter shows 10 ms, and 25 - 10 = 15 ms is within the timeout, so
    the episode is recounted as a host stall."""
    from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken

    ms = 1_000_000
    dog = StalenessWatchdog(0.015)
    dog.evaluate(100 * ms, 100 * ms, [Taken(100 * ms)], steal_ns=50 * ms)
    assert dog.evaluate(115_500_000, 115_500_000, [], steal_ns=50 * ms) is Staleness.STALE_STREAM
    assert (dog.stale_streams, dog.host_stalls) == (1, 0)
    assert dog.evaluate(125 * ms, 125 * ms, [Taken(125 * ms)], steal_ns=60 * ms) is Staleness.FRESH
    assert (dog.stale_streams, dog.host_stalls) == (0, 1)


def test_a_queue_wait_the_host_explains_is_a_host_stall() -> None:
    """15 ms timeout.  The consumer last ran at 100 ms; at 120 ms it takes a sample received at
    101 ms: 19 ms in its queue.  With 10 ms of steal since it last ran, 9 ms are left, within
    the timeout: the host took its CPU (a host stall, not its own overrun).  With no steal it
    is its own overrun; a 45 ms wait with the same 10 ms of steal leaves 35 ms: its own.  If
    the steal shows up only at the next evaluation (accounted when the stolen CPU runs
    again), the overrun is recounted as a host stall then."""
    from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken

    ms = 1_000_000
    dog = StalenessWatchdog(0.015)
    assert dog.evaluate(100 * ms, 100 * ms, [Taken(100 * ms, 100 * ms)],
                        steal_ns=50 * ms) is Staleness.FRESH
    assert dog.evaluate(120 * ms, 120 * ms, [Taken(101 * ms, 101 * ms)],
                        steal_ns=60 * ms) is Staleness.HOST_STALL
    assert (dog.host_stalls, dog.own_overruns) == (1, 0)
    assert dog.evaluate(125 * ms, 125 * ms, [Taken(125 * ms, 125 * ms)],
                        steal_ns=60 * ms) is Staleness.FRESH
    assert dog.evaluate(145 * ms, 145 * ms, [Taken(126 * ms, 126 * ms)],
                        steal_ns=60 * ms) is Staleness.OWN_OVERRUN
    assert dog.evaluate(150 * ms, 150 * ms, [Taken(150 * ms, 150 * ms)],
                        steal_ns=60 * ms) is Staleness.FRESH
    assert (dog.host_stalls, dog.own_overruns) == (1, 1)
    assert dog.evaluate(200 * ms, 200 * ms, [Taken(155 * ms, 155 * ms)],
                        steal_ns=70 * ms) is Staleness.OWN_OVERRUN
    assert dog.evaluate(205 * ms, 205 * ms, [Taken(205 * ms, 205 * ms)],
                        steal_ns=70 * ms) is Staleness.FRESH
    assert (dog.host_stalls, dog.own_overruns) == (1, 2)
    # Late accounting (after the 45 ms wait's settling time, 30 ms from its end at 205 ms):
    # the 19 ms wait is judged with no steal yet, then 10 ms show up 5 ms after it ended.
    assert dog.evaluate(300 * ms, 300 * ms, [Taken(300 * ms, 300 * ms)],
                        steal_ns=70 * ms) is Staleness.FRESH
    assert dog.evaluate(320 * ms, 320 * ms, [Taken(301 * ms, 301 * ms)],
                        steal_ns=70 * ms) is Staleness.OWN_OVERRUN
    assert (dog.host_stalls, dog.own_overruns) == (1, 3)
    assert dog.evaluate(325 * ms, 325 * ms, [Taken(325 * ms, 325 * ms)],
                        steal_ns=70 * ms) is Staleness.FRESH
    assert dog.evaluate(330 * ms, 330 * ms, [Taken(330 * ms, 330 * ms)],
                        steal_ns=80 * ms) is Staleness.FRESH
    assert (dog.host_stalls, dog.own_overruns) == (2, 2)
    # Steal that shows up after the settling time (31 ms after the wait ended) is another
    # episode's: the overrun stays the consumer's own.
    assert dog.evaluate(420 * ms, 420 * ms, [Taken(401 * ms, 401 * ms)],
                        steal_ns=80 * ms) is Staleness.OWN_OVERRUN
    assert dog.evaluate(425 * ms, 425 * ms, [Taken(425 * ms, 425 * ms)],
                        steal_ns=80 * ms) is Staleness.FRESH
    assert dog.evaluate(456 * ms, 456 * ms, [Taken(456 * ms, 456 * ms)],
                        steal_ns=90 * ms) is Staleness.FRESH
    assert (dog.host_stalls, dog.own_overruns) == (2, 3)


def test_the_counter_s_rounding_is_given_one_tick() -> None:
    """/proc/stat counts steal in 10 ms ticks, each reading rounded down: a counter that moved
    by one tick may stand for up to 20 ms of true steal.  15 ms timeout: a 34 ms silence is
    19 ms beyond it; 10 ms counted (up to 20 ms true) explains it, a 36 ms silence (21 ms
    beyond) it does not."""
    from rbla_ros.control.realtime import STEAL_RESOLUTION_NS
    from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken

    assert STEAL_RESOLUTION_NS == 10 * MS  # CLK_TCK 100 on Linux
    for silence_ms, verdict in ((34, Staleness.HOST_STALL), (36, Staleness.STALE_STREAM)):
        dog = StalenessWatchdog(0.015)
        dog.evaluate(100 * MS, 100 * MS, [Taken(100 * MS)], steal_ns=0)
        assert dog.evaluate((100 + silence_ms) * MS, (100 + silence_ms) * MS, [],
                            steal_ns=10 * MS) is verdict


def test_sample_gaps_say_where_the_worst_gaps_time_went() -> None:
    """Samples bridged every 5 ms, then one 18 ms after the last: its stamp is 16 ms before
    its kernel receipt (late upstream) and it was published 0.5 ms after that (the bridge was
    on time).  A timed-out link's silence is no gap."""
    from rbla_ros.can.link import SampleGaps

    gaps = SampleGaps()
    for k in range(3):
        t = k * 5 * MS
        gaps.add(t, t - 300_000, t - 100_000, t)
    t = 10 * MS + 18 * MS
    gaps.add(t, t - 16_500_000, t - 500_000, t)
    assert gaps.worst_ns == 18 * MS
    assert (gaps.upstream_ns, gaps.in_bridge_ns) == (16 * MS, 500_000)
    assert gaps.describe() == ('18.00 ms (its last sample: 16.00 ms from its stamp to the '
                               'socket, 0.50 ms in the bridge)')
    gaps.pause()
    gaps.add(t + 1000 * MS, 0, 0, 0)  # after a time-out: the next sample starts afresh
    assert gaps.worst_ns == 18 * MS


def test_another_cpus_steal_explains_a_wait_only_while_the_consumer_was_queued() -> None:
    """A two-CPU machine, 15 ms timeout.  The consumer last ran at 100 ms on CPU 0; at 140 ms
    it takes a sample received at 101 ms: 39 ms in its queue, 24 ms beyond the timeout.

    * 30 ms of steal on CPU 1 while the consumer was not queued (1 ms on a CPU, the rest
      unseen): another CPU's steal explains none of it: its own overrun.
    * The same 30 ms on its own CPU 0: it explains the unseen time (30 + 10 ms of counter
      rounding >= 24 ms): a host stall.
    * 30 ms on CPU 1 while it was queued 30 ms: a stolen CPU's tasks ran ahead of it here, so
      the queued time is explained: a host stall.
    * It moved from CPU 0 to CPU 1, each stole 12 ms, and it was never queued: the larger
      counts, not the sum, 12 + 10 = 22 ms < 24 ms: its own overrun (the sum, 34 ms, would
      have excused it).
    A 40 ms silence of the stream (25 ms beyond): its writers run on any CPU, so 30 ms of
    steal on CPU 1 explains it; 12 ms on each CPU (22 ms with the rounding) does not.
    """
    from rbla_ros.control.realtime import HostView
    from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken

    def wait(steal: dict[int, int], cpu: int, ran: int, queued: int) -> Staleness:
        dog = StalenessWatchdog(0.015)
        dog.evaluate(100 * MS, 100 * MS, [Taken(100 * MS, 100 * MS)],
                     host=HostView(100 * MS, {0: 0, 1: 0}, cpu=0))
        return dog.evaluate(140 * MS, 140 * MS, [Taken(101 * MS, 101 * MS)],
                            host=HostView(140 * MS, steal, cpu=cpu, ran_ns=ran,
                                          queued_ns=queued))

    assert wait({0: 0, 1: 30 * MS}, 0, MS, 0) is Staleness.OWN_OVERRUN
    assert wait({0: 30 * MS, 1: 0}, 0, MS, 0) is Staleness.HOST_STALL
    assert wait({0: 0, 1: 30 * MS}, 0, MS, 30 * MS) is Staleness.HOST_STALL
    assert wait({0: 12 * MS, 1: 12 * MS}, 1, MS, 0) is Staleness.OWN_OVERRUN

    def silence(steal: dict[int, int]) -> Staleness:
        dog = StalenessWatchdog(0.015)
        dog.evaluate(100 * MS, 100 * MS, [Taken(100 * MS)],
                     host=HostView(100 * MS, {0: 0, 1: 0}, cpu=0))
        return dog.evaluate(140 * MS, 140 * MS, [], host=HostView(140 * MS, steal, cpu=0))

    assert silence({0: 0, 1: 30 * MS}) is Staleness.HOST_STALL
    assert silence({0: 12 * MS, 1: 12 * MS}) is Staleness.STALE_STREAM


def test_no_steal_explains_more_than_the_time_that_passed() -> None:
    """Between two readings 10 ms apart a CPU cannot lose more than 10 ms: a counter that says
    30 ms (its rounding, or steal from before the first reading) is capped at 10 ms.  The split
    of the thread's time: 10 ms elapsed, 2 ms on a CPU, 3 ms queued, so 5 ms neither."""
    from rbla_ros.control.realtime import HostView, stolen_on

    before = HostView(100 * MS, {0: 0, 1: 0}, cpu=0, ran_ns=50 * MS, queued_ns=7 * MS)
    after = HostView(110 * MS, {0: 30 * MS, 1: 4 * MS}, cpu=0, ran_ns=52 * MS, queued_ns=10 * MS)
    split = after.since(before)
    assert (split.elapsed_ns, split.ran_ns, split.queued_ns, split.unseen_ns) == (
        10 * MS, 2 * MS, 3 * MS, 5 * MS)
    assert (split.stolen_ns, split.stolen_any_ns) == (10 * MS, 10 * MS)
    assert split.describe() == ('ran 2.0 ms, queued 3.0 ms, neither 5.0 ms, steal of its CPUs '
                                '10 ms, of any CPU 10 ms')
    # The host's part: own-CPU steal up to the unseen 5 ms, any CPU's up to the queued 3 ms.
    assert split.host_ns() == 8 * MS
    assert stolen_on([1], before.steal_ns, after.steal_ns) == 4 * MS
    assert stolen_on([-1], before.steal_ns, after.steal_ns) == 30 * MS  # unknown: any CPU


def test_an_own_overrun_says_where_the_consumers_time_went() -> None:
    """The consumer evaluated at 100 ms; at 125 ms it takes a sample received at 101 ms (24 ms
    in its queue, past the 15 ms timeout, no steal: its own overrun).  Its thread was on a CPU
    for 20 ms of those 25 and queued for 1 ms, so 4 ms were neither; the log line says so."""
    from rbla_ros.control.realtime import HostView
    from rbla_ros.control.watchdog import Staleness, StalenessWatchdog, Taken

    dog = StalenessWatchdog(0.015)
    dog.evaluate(100 * MS, 100 * MS, [Taken(100 * MS, 100 * MS)],
                 host=HostView(100 * MS, {0: 0}, cpu=0, ran_ns=0, queued_ns=0))
    assert dog.evaluate(125 * MS, 125 * MS, [Taken(101 * MS, 101 * MS)],
                        host=HostView(125 * MS, {0: 0}, cpu=0, ran_ns=20 * MS,
                                      queued_ns=MS)) is Staleness.OWN_OVERRUN
    assert dog.describe(125 * MS, 125 * MS).endswith(
        '; since the consumer last ran it ran 20.0 ms, queued 1.0 ms, neither 4.0 ms, '
        'steal of its CPUs 0 ms, of any CPU 0 ms')


def test_spin_margin_comes_down_to_the_hosts_oversleep() -> None:
    """Every sleep 15 us late, a 100 us ceiling: the tracked quantile starts at 100 us and falls
    by 0.2 us a wake-up, so after 200 it is 60 us (the margin 60 + 5 = 65 us), and after 425 it
    is 15 us.  From then on it is below 15 us after one more (14.8), 15 us is above it and it
    steps up by 0.2 x 0.99 / 0.01 = 19.8 us to 34.6, and falls back in 99 wake-ups: a cycle of
    100 with one wake-up above, the 1 % of the 99th percentile.  The margin stays in
    [14.8 + 5, 34.6 + 5] us and no wake-up is late (15 us is always within it).
    """
    margin = SpinMargin(100_000)
    assert margin.ns == 100_000
    for _ in range(200):
        margin.woke(15_000)
    assert margin.ns == 65_000
    for _ in range(300):
        margin.woke(15_000)
    seen = []
    for _ in range(1000):
        seen.append(margin.ns)
        margin.woke(15_000)
    assert min(seen) == 19_800 and max(seen) == 39_600
    assert sum(1 for ns in seen if ns == 39_600) == 10  # one step up per 100 wake-ups


def test_spin_margin_is_not_held_up_by_rare_spikes() -> None:
    """Sleeps 10 us late but every 200th 80 us (0.5 %), a 100 us ceiling.

    While the quantile is above 10 us it falls 0.2 us a wake-up and a spike lifts it 19.8 us
    (if it is below 80): per 200 wake-ups net 199 x 0.2 - 19.8 = 20 us down, so it comes down
    to 10 us.  There a 10 us wake-up above it lifts it to at most 9.8 + 19.8 = 29.6, a spike on
    top to 49.4, and 99 falls bring it back below 29.6 before the next spike: the margin stays
    at or below 49.4 + 5 us.  It never drops below 9.8 + 5 = 14.8 us, so no 10 us wake-up is
    late; only the spikes are, 0.5 % of them.  (A running maximum would hold it at 80 us.)
    """
    margin = SpinMargin(100_000)
    late = []
    for k in range(10_000):
        over = 80_000 if k % 200 == 199 else 10_000
        if k >= 8_000:
            late.append(over > margin.ns)
            assert 14_800 <= margin.ns <= 54_400
        margin.woke(over)
    assert sum(late) == 10  # the 10 spikes of the last 2000 wake-ups


def test_spin_margin_moves_one_step_on_a_spike_and_stops_at_the_ceiling() -> None:
    margin = SpinMargin(100_000)
    for _ in range(5000):
        margin.woke(5_000)
    low = margin.quantile_ns
    assert 4_800 <= low <= 24_600
    margin.woke(3_000_000)  # a host stall: one step up, not to the stall
    assert margin.quantile_ns == low + 19_800
    for _ in range(20):
        margin.woke(3_000_000)
    assert margin.ns == 100_000  # never above the ceiling
    never = SpinMargin(0)
    never.woke(50_000)
    assert never.ns == 0
    with pytest.raises(ConfigError, match='spin_margin_us'):
        SpinMargin(-1)


def test_wait_until_learns_the_margin_from_its_sleep() -> None:
    """A fake sleep that ends 20 us late: the wait asks to wake 100 us (the margin) before the
    1 ms deadline, wakes 80 us before it, spins to it, and learns from the oversleep."""
    now = [0]

    def clock() -> int:
        return now[0]

    def sleep(seconds: float) -> None:
        now[0] += int(seconds * 1e9) + 20_000

    def spin_clock() -> int:
        now[0] += 1_000
        return now[0]

    margin = SpinMargin(100_000)
    woke = wait_until(1 * MS, spin_margin_ns=margin, now_ns=spin_clock, sleep=sleep)
    assert 1 * MS <= woke < 1 * MS + 1_000
    # 21 us late (the clock reading after the sleep adds 1 us): below the 100 us start, a step
    # down of 0.2 us.
    assert margin.quantile_ns == 99_800
    assert clock() == woke
