"""The rig as an ECU: the shared-memory ring, the runner's rows, the wall loop on a fake clock,
and the rig's own process (it never imports rclpy)."""

from __future__ import annotations

import os
from pathlib import Path
import time

from conftest import RIG_YAML
import numpy as np
import pytest

from rbla_ros.control.timing import Tick
from rbla_ros.ecu import record as rec
from rbla_ros.ecu.ring import clean_stale, PREFIX, ShmRing
from rbla_ros.ecu.runner import OneRow, PlantRunner
from rbla_ros.ecu.wall import WallLoop
from rbla_ros.params.specs import load_params_file, plant_specs

MS = 1_000_000


def rig_values(**changes: object) -> dict[str, object]:
    values = load_params_file(RIG_YAML, 'plant_emulator', plant_specs('rig'))
    values.update(changes)
    return dict(values)


# -- the ring -----------------------------------------------------------------------------

def test_the_ring_hands_rows_over_in_order_and_drops_when_full() -> None:
    ring = ShmRing.create('test_order', 3, capacity=4)
    producer = ShmRing.attach(ring.name)
    try:
        for i in range(3):
            assert producer.push(1_000 + i, [i, 2 * i, 3 * i])
        got = list(ring.drain())
        assert [s for s, _ in got] == [1_000, 1_001, 1_002]
        assert [list(r) for _, r in got] == [[0, 0, 0], [1, 2, 3], [2, 4, 6]]
        # Capacity 4: the fifth unread row is dropped and counted; the producer never waits.
        results = [producer.push(2_000 + i, [i, i, i]) for i in range(6)]
        assert results == [True] * 4 + [False] * 2 and ring.overflows == 2
        assert [s for s, _ in ring.drain(limit=3)] == [2_000, 2_001, 2_002]
        assert producer.push(3_000, [9, 9, 9])  # room again once the reader moved on
        assert [s for s, _ in ring.drain()] == [2_003, 3_000]
        assert ring.pending() == 0
    finally:
        producer.close()
        ring.close()
    assert not Path('/dev/shm', ring.name.lstrip('/')).exists()  # the creator unlinked it


def test_an_attached_side_never_unlinks_the_ring() -> None:
    ring = ShmRing.create('test_attach', 2, capacity=8)
    other = ShmRing.attach(ring.name)
    other.close()
    assert Path('/dev/shm', ring.name.lstrip('/')).exists()
    again = ShmRing.attach(ring.name)  # still there for a second attach
    again.close()
    ring.close()


def test_stale_rings_of_dead_creators_are_removed(tmp_path: Path) -> None:
    dead = tmp_path / f'{PREFIX}999999999_samples'
    live = tmp_path / f'{PREFIX}{os.getpid()}_samples'
    dead.write_bytes(b'x')
    live.write_bytes(b'x')
    assert clean_stale(tmp_path) == [dead.name]
    assert live.exists() and not dead.exists()


# -- the runner's rows --------------------------------------------------------------------

def test_rows_follow_the_dividers_and_the_engaged_gear() -> None:
    """rig.yaml: 1000 Hz steps, joint_states at 200 Hz (every 5th step), demand at 100 Hz (every
    10th).  Over 20 steps: STATE at steps 5, 10, 15, 20 and DEMAND at 10 and 20; the stamps are
    t0 + n x 1 ms."""
    runner = PlantRunner(rig_values())
    runner.t0_ns = 7 * MS
    rows: list[tuple[int, int]] = []
    sink = OneRow(lambda ns, row: rows.append((ns, int(row[rec.FLAGS]))))
    runner.advance(20, sink)
    wanted = rec.STATE | rec.DEMAND_DUE
    due = [(ns, f & wanted) for ns, f in rows if f & wanted]
    assert due == [(12 * MS, rec.STATE), (17 * MS, rec.STATE | rec.DEMAND_DUE),
                   (22 * MS, rec.STATE), (27 * MS, rec.STATE | rec.DEMAND_DUE)]
    assert runner.command(7) is not None and runner.counts['rejected_gear_commands'] == 1
    brake = runner.plant.derailleur.gear_count - 3  # gears 0 brake, 1 idle, 2 launch
    assert runner.command(brake) is None
    changed = []
    sink = OneRow(lambda ns, row: changed.append(int(row[rec.ENGAGED]))
                  if int(row[rec.FLAGS]) & rec.ENGAGED_CHANGED else None)
    runner.advance(2000, sink)  # the chain takes half an axle turn to move
    assert changed == [brake]


# -- the wall loop on a fake clock --------------------------------------------------------

class FakeClock:
    """Monotonic and wall time that move only when the loop sleeps or spins."""

    def __init__(self) -> None:
        self.ns = 1_000 * MS
        self.offset = 1_700_000_000 * 1_000 * MS  # wall minus monotonic

    def now(self) -> int:
        self.ns += 1_000  # each read costs 1 us, so a spin ends
        return self.ns

    def wall(self) -> int:
        return self.ns + self.offset

    def sleep(self, seconds: float) -> None:
        self.ns += int(seconds * 1e9)


def test_the_wall_loop_holds_then_ticks_and_skips_what_it_cannot_catch_up() -> None:
    """5 ms ticks of five 1 ms steps, catch-up 100 steps (20 ticks).  One wake-up 330 ms late:
    66 ticks fell due, 20 run, 46 (230 steps) are skipped, and the stamps after it are where the
    wall clock is, not 230 ms behind it."""
    clock = FakeClock()
    runner = PlantRunner(rig_values())
    stamps: list[int] = []
    sink = OneRow(lambda ns, row: stamps.append(ns) if int(row[rec.FLAGS]) & rec.STATE else None)
    polls = []

    def inputs(now_s: float) -> None:
        polls.append(now_s)
        if len(polls) == 3:
            loop.held = False

    loop = WallLoop(runner, sink, steps_per_tick=5, max_catchup_steps=100, spin_margin_ns=0,
                    inputs=inputs, now_ns=clock.now, wall_ns=clock.wall, sleep=clock.sleep)
    loop.hold()
    assert len(polls) == 3 and not loop.held  # held for two 5 ms polls
    runner.t0_ns = clock.wall()
    start = clock.now()
    t0 = runner.t0_ns
    loop.tick(Tick(run=1, missed=0, skipped=0, late_ns=0), start + 5 * MS)
    assert stamps == [t0 + 5 * MS]
    loop.tick(Tick(run=20, missed=65, skipped=46, late_ns=325 * MS), start + 335 * MS)
    assert loop.skipped_steps == 230 and runner.steps == 105
    # 20 more samples, the last stamped at the wake-up: 5 + 330 ms after the start.
    assert len(stamps) == 21 and stamps[-1] == t0 + 335 * MS
    # Where it skipped, as /diagnostics and the summary say it: after the last step before the
    # skip (t0 + 5 ms), 230 steps; a reader of a recording parses it back.
    from rbla_ros.ecu.wall import describe_skips, parse_skips

    assert list(loop.skip_episodes) == [(t0 + 5 * MS, 230)]
    text = loop.timing()['skip_episodes']
    assert text == describe_skips([(t0 + 5 * MS, 230)]) == f'{(t0 + 5 * MS) * 1e-9:.6f}:230'
    assert parse_skips(str(text)) == [(pytest.approx((t0 + 5 * MS) * 1e-9), 230)]
    assert parse_skips('none') == [] and describe_skips([]) == 'none'


def test_the_wall_loop_runs_on_absolute_deadlines() -> None:
    """Run the real loop on the fake clock for 50 ticks: every deadline met, the period error
    is the fake clock's 1 us read cost at most, and the samples are 5 ms apart."""
    clock = FakeClock()
    runner = PlantRunner(rig_values())
    stamps: list[int] = []
    sink = OneRow(lambda ns, row: stamps.append(ns) if int(row[rec.FLAGS]) & rec.STATE else None)
    loop: WallLoop

    def on_tick(now_ns: int) -> None:
        if runner.steps >= 250:
            loop.stop()

    loop = WallLoop(runner, sink, steps_per_tick=5, max_catchup_steps=100,
                    spin_margin_ns=100_000, inputs=lambda now_s: setattr(loop, 'held', False),
                    on_tick=on_tick, now_ns=clock.now, wall_ns=clock.wall, sleep=clock.sleep)
    loop.run()
    timing = loop.timing()
    assert timing['missed_deadlines'] == 0 and timing['skipped_steps'] == 0
    assert float(timing['period_error_max_us']) <= 3.0
    assert len(stamps) == 51 and set(np.diff(stamps)) == {5 * MS}  # t = 0, then 50 ticks


# -- the rig's own process ----------------------------------------------------------------

def test_the_rig_process_runs_without_rclpy_and_streams_every_sample() -> None:
    """300 samples (1.5 s) of the rig in its own process: every 5 ms with no gap, the process never
    imports rclpy (its own word and its memory map), and it stops when told."""
    from rbla_ros.ecu.link import EcuLink

    link = EcuLink(rig_values(wait_for_controller=False), priority=80, cpus=None,
                   lock_memory=False, wall_stamps=True)
    link.start()
    stamps: list[int] = []
    status: dict[str, object] = {}
    maps = ''
    try:
        end = time.monotonic() + 20
        while time.monotonic() < end and len(stamps) < 300:
            rows, lines = link.wait(0.05)
            stamps += [ns for ns, row in rows if int(row[rec.FLAGS]) & rec.STATE]
            for line in lines:
                status = line if line['type'] == 'status' else status
            if not maps and status.get('pid'):
                maps = Path(f'/proc/{status["pid"]}/maps').read_text()
    finally:
        code = link.close()
    assert code == 0, link.final
    assert status['rclpy_imported'] is False and 'librcl' not in maps and maps
    final = link.final
    assert final is not None and final['failure'] == ''
    # Every gap beyond the 5 ms period is time the loop skipped and counted (1 ms steps).  At
    # SCHED_FIFO (root here, as in CI) there is none.
    gaps = np.diff(stamps)
    assert len(stamps) >= 300 and np.all(gaps % (5 * MS) == 0)
    assert int(np.sum(gaps - 5 * MS)) <= int(final['skipped_steps']) * MS  # type: ignore[call-overload]
    if 'SCHED_FIFO 80' in str(final['scheduling']):
        assert set(gaps) == {5 * MS} and final['skipped_steps'] == 0, final['scheduling']
    assert not list(Path('/dev/shm').glob(f'{PREFIX}{os.getpid()}_*'))  # rings removed


@pytest.mark.parametrize('bad', [{'rate_hz': 1000.0, 'publish_rate_hz': 300.0}])
def test_the_runner_refuses_bad_values_by_name(bad: dict[str, object]) -> None:
    from rbla_ros.errors import ConfigError

    with pytest.raises(ConfigError, match='publish_rate_hz'):
        PlantRunner(rig_values(**bad))


# -- lock-step and follow on a fake clock -------------------------------------------------

def test_lockstep_steps_one_control_period_per_answer() -> None:
    """sedan.yaml: 1 kHz steps, a 0.1 s control period: 100 steps per answer.  The first send
    waits for the controller's READY and the matched writers; an answer to another stamp is
    stray and steps nothing; no answer within the 0.5 s timeout re-sends."""
    from conftest import ROOT

    from rbla_ros.ecu.stepping import LockstepStepper

    values = dict(load_params_file(str(ROOT / 'config' / 'sedan.yaml'), 'plant_emulator',
                                   plant_specs('sedan')))
    runner = PlantRunner(values)
    step = LockstepStepper(runner, timeout_ns=500 * MS, control_steps=100)
    rows: list[int] = []
    sink = OneRow(lambda ns, row: rows.append(ns))
    assert step.poll(0, matched=True) is None           # no READY yet
    step.sender.on_ready(matched=True)
    assert step.poll(1 * MS, matched=False) is None      # writers not matched
    assert step.poll(2 * MS, matched=True) == 'start'
    assert step.sent(2 * MS) == 0                         # lock-step stamps start at 0
    assert step.answer(5, 1, sink) == (False, None, False)  # stray: not the pending stamp
    assert step.status()['stray_acks'] == 1 and runner.steps == 0
    assert step.poll(400 * MS, matched=True) is None
    assert step.poll(503 * MS, matched=True) == 'resend'   # 501 ms without an answer
    send, why, _ = step.answer(0, 1, sink)
    assert send and why is None and runner.steps == 100
    assert step.sent(600 * MS) == 100 * MS and step.status()['lockstep_timeouts'] == 1
    assert step.answer(100 * MS, 9, sink)[1] is not None  # a refused gear is named


def test_follow_holds_then_steps_with_the_clock_and_skips_a_jump() -> None:
    """1 ms steps, catch-up 100: held, the origin moves with the clock; started, 5 ms of clock
    run 5 steps; a 1 s jump runs 100 and skips 900, and the stamps stay on the clock."""
    from rbla_ros.ecu.stepping import FollowStepper

    runner = PlantRunner(rig_values())
    follow = FollowStepper(runner, max_catchup=100)
    sink = OneRow(lambda ns, row: None)
    follow.tick(10 * MS, sink, started=False)
    follow.tick(50 * MS, sink, started=False)
    assert runner.steps == 0 and runner.stamp_ns() == 50 * MS
    follow.tick(55 * MS, sink, started=True)
    assert runner.steps == 5 and runner.stamp_ns() == 55 * MS
    follow.tick(1055 * MS, sink, started=True)
    assert runner.steps == 105 and follow.status()['skipped_steps'] == 900
    assert runner.stamp_ns() == 1055 * MS


def test_a_miss_is_the_hosts_only_if_this_cpus_steal_explains_it(tmp_path: Path) -> None:
    """A fake /proc/stat (fields: user nice system idle iowait irq softirq steal; CLK_TCK 100
    here, so 1 tick = 10 ms): CPU 1 stole 3 ticks = 30 ms, CPU 0 none.  A tick 12 ms late on
    a 5 ms period is a miss whose 7 ms beyond the period a 10 ms steal explains, and 2 ms of
    steal does not; steal on the other CPU never does; steal larger than the lateness is capped
    at it."""
    from rbla_ros.control import realtime

    stat = tmp_path / 'stat'
    stat.write_text('cpu  10 0 10 100 0 0 0 3 0 0\ncpu0 5 0 5 50 0 0 0 0 0 0\n'
                    'cpu1 5 0 5 50 0 0 0 3 0 0\nintr 12345 0 0\n')
    tick = 1_000_000_000 // os.sysconf('SC_CLK_TCK')
    assert realtime.steal_by_cpu(str(stat)) == {0: 0, 1: 3 * tick}
    assert realtime.current_cpu() in range(os.cpu_count() or 1)
    assert realtime.steal_explains(12 * MS, 5 * MS, 10 * MS)
    assert not realtime.steal_explains(12 * MS, 5 * MS, 2 * MS)
    assert not realtime.steal_explains(4 * MS, 5 * MS, 10 * MS)  # on time: not a miss at all
    assert realtime.steal_explains(6 * MS, 5 * MS, 1_000 * MS)   # capped, still explains 1 ms

    # The loop: steal on CPU 1 while the loop runs on CPU 0 explains nothing; on CPU 0 it does.
    # The wake-up 12 ms late passed 2 deadlines (missed_deadlines + 2): explained, both count
    # as the host's, as missed_deadlines counts them.
    for cpu, expected in ((0, 0), (1, 2)):
        steal = {0: 0, 1: 0}
        runner = PlantRunner(rig_values())
        loop = WallLoop(runner, OneRow(lambda ns, row: None), steps_per_tick=5,
                        max_catchup_steps=100, spin_margin_ns=0, inputs=lambda now_s: None,
                        steal=lambda s=steal: dict(s), cpu=lambda c=cpu: c)
        loop.tick(Tick(run=3, missed=2, skipped=0, late_ns=12 * MS), 12 * MS)
        # The counter accounts a stolen CPU's steal only after it runs again: the miss is
        # judged 30 ms later (STEAL_SETTLE_NS), with the steal read then.
        steal[1] = 20 * MS  # 20 ms stolen on CPU 1 since the baseline, counted late
        loop.tick(Tick(run=1, missed=0, skipped=0, late_ns=0), 30 * MS)
        assert loop.host_missed == 0, cpu  # not judged yet: 12 + 30 ms is 42 ms, not before
        loop.tick(Tick(run=1, missed=0, skipped=0, late_ns=0), 42 * MS)
        assert loop.host_missed == expected, cpu
    # Asleep on CPU 1 (the last tick ended there), late, awake on CPU 0: CPU 1's steal
    # explains the late wake-up although the loop now runs elsewhere.
    steal = {0: 0, 1: 0}
    where = iter([1, 0, 0, 0, 0, 0])
    loop = WallLoop(PlantRunner(rig_values()), OneRow(lambda ns, row: None), steps_per_tick=5,
                    max_catchup_steps=100, spin_margin_ns=0, inputs=lambda now_s: None,
                    steal=lambda: dict(steal), cpu=lambda: next(where))
    loop._last_cpu = 1  # noqa: SLF001 (as run() leaves it on CPU 1)
    next(where)
    loop.tick(Tick(run=3, missed=2, skipped=0, late_ns=12 * MS), 12 * MS)
    steal[1] = 20 * MS
    loop.tick(Tick(run=1, missed=0, skipped=0, late_ns=0), 42 * MS)
    assert loop.host_missed == 2
    # At the end of the run: a miss still waiting is waited out (judged at 12 + 30 ms, now is
    # 20 ms: 22 ms of sleep) and judged; with none waiting, no sleep.
    steal, slept = {0: 0, 1: 0}, []
    loop = WallLoop(PlantRunner(rig_values()), OneRow(lambda ns, row: None), steps_per_tick=5,
                    max_catchup_steps=100, spin_margin_ns=0, inputs=lambda now_s: None,
                    now_ns=lambda: 20 * MS, sleep=slept.append, steal=lambda: dict(steal),
                    cpu=lambda: 1, schedstat=lambda: (0, 0))
    loop.tick(Tick(run=3, missed=2, skipped=0, late_ns=12 * MS), 12 * MS)
    steal[1] = 20 * MS
    loop.finish()
    assert slept == [pytest.approx(0.022)] and loop.host_missed == 2
    loop.finish()
    assert len(slept) == 1
    # A counter that moved by one clock tick may be short of the true steal by up to one more
    # (each reading is rounded down): 10 ms counted explains 17 ms beyond the period, 0 ms
    # counted explains nothing.
    assert realtime.steal_explains(22 * MS, 5 * MS, 10 * MS, 10 * MS)
    assert not realtime.steal_explains(32 * MS, 5 * MS, 10 * MS, 10 * MS)
    assert not realtime.steal_explains(12 * MS, 5 * MS, 0, 10 * MS)


def test_a_miss_the_guest_never_scheduled_is_not_the_rigs() -> None:
    """The thread's schedstat (on-CPU, queued) against a fake clock, 5 ms ticks, 0.2 ms spin
    margin.  The last tick ended at 0.5 ms; the next deadline is 5 ms, so the loop sleeps to
    4.8 ms.  It wakes at 12 ms (7 ms late: 2 ms beyond the period made the miss):

    * on a CPU 0.1 ms and queued 0 ms since: 12 - 0.5 - 4.3 - 0.1 = 7.1 ms the guest never saw
      (its timer came late): not the rig's, counted at once;
    * queued 6.8 ms (a higher-priority thread of the guest had the CPU): 0.3 ms unseen, short
      of the 2 ms: the rig's own (and no steal to explain it later);
    * after a tick that itself ended at 11.9 ms (an overrun of its own): 0.1 - 0.1 = 0 unseen.
    """
    def loop_with(sched: list[tuple[int, int]]) -> WallLoop:
        loop = WallLoop(PlantRunner(rig_values()), OneRow(lambda ns, row: None),
                        steps_per_tick=5, max_catchup_steps=100, spin_margin_ns=200_000,
                        inputs=lambda now_s: None, now_ns=lambda: 13 * MS,
                        steal=lambda: {0: 0}, cpu=lambda: 0, schedstat=lambda: sched[-1])
        loop._sched, loop._end_ns = sched[0], 500_000  # noqa: SLF001 (as the last tick left it)
        return loop

    late = Tick(run=2, missed=1, skipped=0, late_ns=7 * MS)
    for after, unseen in (((1_100_000, 2_000_000), True), ((1_100_000, 8_800_000), False)):
        loop = loop_with([(1_000_000, 2_000_000), after])
        loop.tick(late, 12 * MS)
        assert (loop.unscheduled_misses, loop.host_missed) == (int(unseen), int(unseen))
    loop = loop_with([(1_000_000, 2_000_000), (1_100_000, 2_000_000)])
    loop._end_ns = 11_900_000  # noqa: SLF001
    loop.tick(late, 12 * MS)
    assert loop.unscheduled_misses == 0
    loop.settle()
    assert loop.host_missed == 0


def test_the_softirq_threads_are_read_and_described() -> None:
    """Every CPU has a ksoftirqd/N thread; each is read with its policy.  Below real time the
    description says what that costs; at SCHED_FIFO 1 it does not."""
    from rbla_ros.control.realtime import softirq_threads, SoftirqThreads

    found = softirq_threads()
    assert len(found.threads) == os.cpu_count()
    assert all(p in ('SCHED_OTHER', 'SCHED_FIFO', 'SCHED_RR') for p, _ in found.threads.values())
    assert SoftirqThreads({14: ('SCHED_FIFO', 1), 24: ('SCHED_FIFO', 1)}).describe() == \
        'SCHED_FIFO 1 (2 threads)'
    slow = SoftirqThreads({14: ('SCHED_OTHER', 0), 24: ('SCHED_FIFO', 1)})
    assert not slow.realtime
    assert slow.describe() == ('SCHED_FIFO 1, SCHED_OTHER (2 threads): deferred packets wait '
                               'behind busy tasks')
    assert SoftirqThreads({}).describe() == 'none found' and not SoftirqThreads({}).realtime
