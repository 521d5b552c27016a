"""The fault scenarios end to end: the library through ``rbla_hil``, read back independently.

* The lock-step library runs in full (``rbla_hil run --timing lockstep``) and every scenario
  passes; its JUnit XML names each one.
* Three recordings are read with ``rosbags`` (not rbla_ros's reader) and judged by hand, from
  the paper's rig: the report's verdicts must agree.
* A deliberately unsafe controller (supervision off, no slip margin) fails exactly the checks
  that guard against it, the runner exits 1, and ``rbla_hil compare`` lists what changed.
* One wall-time CAN scenario runs in a network namespace of its own.
* The two one-commander scenarios (a stray node on DDS, a second sender on the bus) pass.

Budget: about 1.5 minutes, most of it the library (18 lock-step scenarios of 5 s each, two
at a time).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import sys
from xml.etree import ElementTree

from conftest import Background, ROOT, skip_bus_test
import pytest

from rbla_ros.apps.processes import netns_unavailable

SCENARIOS = ROOT / 'config' / 'scenarios'
STRAP_RAD = 0.9 / 0.184  # the strap's stop, §6: strap length / spool radius


def hil(*args: str, timeout_s: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'rbla_ros.apps.hil', *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout_s, env=dict(os.environ))


LIBRARY_ARGS = ['run', '--timing', 'lockstep', '--jobs', '2', '--out', '{out}', '--label',
                'supervised']
UNSAFE = ('spring_angle_freeze_braking', 'derailleur_slip', 'spring_angle_noise')
UNSAFE_ARGS = ['run', '--jobs', '2', *(str(SCENARIOS / f'{n}.yaml') for n in UNSAFE),
               '--out', '{out}', '--label', 'unsafe', '--set', 'mode_controller.supervision=false',
               '--set', 'mode_controller.slip_margin_rad=0.0']
# Both are lock-step runs: they start with the session, beside the core tests (conftest).
HIL = ['-m', 'rbla_ros.apps.hil']
Background.add('library', 'library', HIL + LIBRARY_ARGS, 50)
Background.add('unsafe', 'unsafe_run', HIL + UNSAFE_ARGS, 60)


@pytest.fixture(scope='module')
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    code, output, out = Background.result('library', tmp_path_factory.mktemp('hil'))
    failed = [line for line in output.splitlines() if ': FAIL ' in line]
    assert code == 0, '\n'.join(failed + [output[-4000:]])
    return out


@pytest.fixture(scope='module')
def unsafe_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, Path]:
    return Background.result('unsafe', tmp_path_factory.mktemp('unsafe'))


def test_the_lockstep_library_passes_with_a_report_per_run(library: Path) -> None:
    suite = ElementTree.parse(library / 'junit.xml').getroot()
    names = {c.get('classname') for c in suite.iter('testcase')}  # a case per check
    lockstep = sorted(p.stem for p in SCENARIOS.glob('*.yaml')
                      if 'timing: lockstep' in p.read_text(encoding='utf-8'))
    assert sorted(names) == lockstep and suite.get('failures') == '0'
    text = (library / 'report.md').read_text(encoding='utf-8')
    for name in lockstep:
        assert (library / name / f'{name}.png').stat().st_size > 10_000
        assert f'![{name}]({name}/{name}.png)' in text
    table = (library / 'summary.txt').read_text(encoding='utf-8')
    assert f'{len(lockstep)} of {len(lockstep)} scenarios passed' in table


def read(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of a bag, decoded by rosbags, by topic: (log time, message)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def stamp(msg: object) -> float:
    h = msg.header if hasattr(msg, 'header') else msg  # type: ignore[attr-defined]
    return h.stamp.sec + h.stamp.nanosec * 1e-9  # type: ignore[attr-defined]


def verdicts(run: Path, name: str) -> dict[str, bool]:
    doc = json.loads((run / 'results.json').read_text(encoding='utf-8'))
    scenario = next(s for s in doc['scenarios'] if s['name'] == name)
    return {c['label']: c['passed'] for c in scenario['checks']}


def test_hand_checked_readings_agree_with_the_report(library: Path) -> None:
    """Three recordings, judged from their bags alone.

    healthy_rig: the controller ends braking at its full threshold, 4.8 - pi/16 - 0.05 - 0.2
    rad less the speed look-ahead (0.02 + 0.01 s) x 0.0625 x 4 pi = 0.0236 rad; the half turn of
    the shift to idle then winds pi/16 more, and one 10 ms control period at 0.785 rad/s at most
    0.008 rad: the peak is 4.5265 .. 4.5345 rad, inside the strap's 4.891 rad.

    spring_angle_freeze_braking: frozen at 2.15 rad (26.2 N·m) from 4 s while winding 0.785
    rad/s, the torque leaves the 0.5 + 0.03 x 26.2 = 1.29 N·m band after 1.29 / 9.57 = 0.134 s;
    confirmed 20 ms later and answered within two 10 ms control periods, the controller idles
    by 4.19 s, and brakes never again before the fault ends at 8 s.

    strap_break: from 5 s the spring torque on rbla/truth is 0 for good, and the controller says
    ERROR with 'spring broken' and commands nothing but idle from 5.05 s on.
    """
    full = 4.8 - math.pi / 16 - 0.05 - 0.2 - 0.03 * 0.0625 * 4 * math.pi
    healthy = read(library / 'healthy_rig' / 'bag')
    peak = max(m.position[1] for _, m in healthy['/rbla/truth'])  # type: ignore[attr-defined]
    assert full + math.pi / 16 <= peak <= full + math.pi / 16 + 0.008 < STRAP_RAD
    assert verdicts(library, 'healthy_rig')['spring_limit']

    frozen = read(library / 'spring_angle_freeze_braking' / 'bag')
    acks = [(stamp(m), m.frame_id) for _, m in frozen['/rbla/step_ack']  # type: ignore[attr-defined]
            if m.frame_id != 'ready']  # type: ignore[attr-defined]
    idle_at = next(t for t, g in acks if t >= 4.0 and g == '1')
    assert idle_at <= 4.19
    assert all(g == '1' for t, g in acks if idle_at <= t < 8.0)
    assert max(m.position[1] for _, m in frozen['/rbla/truth']) < STRAP_RAD  # type: ignore
    assert all(verdicts(library, 'spring_angle_freeze_braking').values())

    snapped = read(library / 'strap_break' / 'bag')
    after = [m for _, m in snapped['/rbla/truth'] if stamp(m) >= 5.001]
    assert after and all(m.effort[1] == 0.0 for m in after)  # type: ignore[attr-defined]
    errors = [s.message for _, m in snapped['/diagnostics'] for s in m.status  # type: ignore
              if s.level == 2 and 'mode_controller' in s.name]
    assert any('spring broken' in e for e in errors), errors
    acks = [(stamp(m), m.frame_id) for _, m in snapped['/rbla/step_ack']  # type: ignore
            if m.frame_id != 'ready']  # type: ignore[attr-defined]
    assert all(g == '1' for t, g in acks if t >= 5.05)
    assert all(verdicts(library, 'strap_break').values())


def test_an_unsafe_controller_fails_the_right_checks(
        library: Path, unsafe_run: tuple[int, str, Path]) -> None:
    """Supervision off and no room for a slip: the frozen sensor and the slipping chain both
    wind the strap onto its stop, and nothing reports them; the noise scenario still passes."""
    code, output, out = unsafe_run
    assert code == 1, output
    assert verdicts(out, 'spring_angle_freeze_braking') == {
        'spring_limit': False, 'idle_while_faulted': False,
        'diagnostics_error(spring sensor)': False}
    assert verdicts(out, 'derailleur_slip') == {
        'spring_limit': False, 'diagnostics_error(derailleur slip)': False,
        'idle_while_faulted': True}
    assert verdicts(out, 'spring_angle_noise') == {'spring_limit': True}
    compared = hil('compare', str(library), str(out))
    assert compared.returncode == 1
    assert 'spring_angle_freeze_braking: PASS in supervised, FAIL in unsafe' in compared.stdout
    assert 'derailleur_slip spring_limit: PASS -> FAIL' in compared.stdout
    assert 'spring_angle_noise' not in compared.stdout


def test_a_wall_time_can_scenario(tmp_path: Path) -> None:
    """Bad CRCs and counter jumps over udp_multicast CAN, in a namespace the runner makes."""
    reason = netns_unavailable()
    if reason:
        skip_bus_test('netns', reason)
    out = tmp_path / 'can'
    done = hil('run', str(SCENARIOS / 'can_bad_crc_counter_jump.yaml'), '--out', str(out))
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    assert all(verdicts(out, 'can_bad_crc_counter_jump').values())


def test_the_rig_obeys_one_commander(tmp_path: Path) -> None:
    """A stray node on DDS (stray_commander) and a second GearCommand sender on the bus
    (can_second_sender) while the controller holds a full spring in idle: every check passes,
    so the rig refused the brake commands, stayed in idle, and /diagnostics named the cause."""
    reason = netns_unavailable()
    names = ['stray_commander'] + ([] if reason else ['can_second_sender'])
    out = tmp_path / 'one_commander'
    done = hil('run', *(str(SCENARIOS / f'{n}.yaml') for n in names), '--out', str(out))
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    for name in names:
        got = verdicts(out, name)
        assert got and all(got.values()), (name, got)
    assert set(verdicts(out, 'stray_commander')) == {
        'spring_limit', 'idle_while_faulted(engaged)', 'commands_refused',
        'diagnostics_error(from /stray_commander)'}
    if not reason:  # six checks, six labels: the plant's and the bridge's ERROR both judged
        assert len(verdicts(out, 'can_second_sender')) == 6
    if reason:
        skip_bus_test('netns', reason)
