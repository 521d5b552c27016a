"""The scenario library, scenario files, and the offline checks on recordings built by hand."""

from __future__ import annotations

from pathlib import Path

from conftest import ROOT
import numpy as np
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.faults.spec import KINDS
from rbla_ros.scenario import report
from rbla_ros.scenario.checks import CheckContext, CheckResult, evaluate
from rbla_ros.scenario.recording import DiagnosticRecord, FaultWindow, Recording, Series
from rbla_ros.scenario.scenario import CheckSpec, Scenario

LIBRARY = sorted((ROOT / 'config' / 'scenarios').glob('*.yaml'))
CTX = CheckContext(model='rig', idle_gear=1, limit_rad=0.9 / 0.184, inertia_kg_m2=0.15,
                   spring_rates=(0.0625, 0.0, -0.0625))


def test_the_library_covers_every_fault_kind_at_least_once() -> None:
    scenarios = [Scenario.load(p) for p in LIBRARY]
    assert len(scenarios) >= 15
    kinds = {f.kind for s in scenarios for f in s.schedule.faults}
    assert kinds == set(KINDS), set(KINDS) - kinds
    assert len({s.name for s in scenarios}) == len(scenarios)
    assert any(s.timing == 'wall' and s.topology == 'can' for s in scenarios)
    assert all(s.topology == 'can' for s in scenarios
               if any(f.fault_class == 'bus' for f in s.schedule.faults))


@pytest.mark.parametrize(('text', 'key'), [
    ('name: x\nduration_s: 5\nchecks: [{check: spring_limit}]\ncolour: red\n', 'colour'),
    ('duration_s: -1\nchecks: [{check: spring_limit}]\n', 'duration_s'),
    ('duration_s: 5\ntopology: can\ntiming: lockstep\nchecks: [{check: spring_limit}]\n',
     'timing'),
    ('duration_s: 5\nchecks: []\n', 'checks'),
    ('duration_s: 5\nchecks: [{check: spring_limit}]\nfaults: [{kind: melt, start_s: 1}]\n',
     'faults[0].kind'),
    ('duration_s: 5\nseed: -3\nchecks: [{check: spring_limit}]\n', 'seed'),
    ('duration_s: 5\nchecks: [{check: spring_limit}]\nfaults: [{kind: stray_commander, '
     'start_s: 1}]\n', 'timing'),  # lock-step takes its gears from rbla/step_ack
])
def test_a_bad_scenario_names_the_file_and_the_key(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(ConfigError) as err:
        Scenario.load(path)
    assert err.value.name == f'bad.yaml: {key}', str(err.value)


def recording(commands: list[tuple[float, int]], *, angle_max: float = 4.5,
              faults: list[FaultWindow] | None = None,
              diags: list[DiagnosticRecord] | None = None) -> Recording:
    t = np.linspace(0.0, 10.0, 1001)
    truth = Series(t=t, spring_angle=np.linspace(0.0, angle_max, t.size),
                   axle_speed=np.full(t.size, 12.0))
    return Recording(truth=truth, commands=commands, faults=faults or [],
                     diagnostics=diags or [])


FREEZE = FaultWindow('f0 freeze spring_angle', 'freeze', 'sensor', 4.0, 6.0, 400)


def one(rec: Recording, check: str, **params: object) -> CheckResult:
    return evaluate(rec, CTX, [CheckSpec(check, params)])[0]


def test_idle_while_faulted_reads_the_gear_commands() -> None:
    """Brake from 1 s; the fault 4-6 s.  Idle at 4.08 s passes a 0.1 s limit and fails 0.05 s;
    a brake command at 5 s inside the window fails; one at 6.0 s (the window's end) does not."""
    good = recording([(1.0, 0), (4.08, 1), (6.0, 0)], faults=[FREEZE])
    assert one(good, 'idle_while_faulted', within_s=0.1).passed
    assert not one(good, 'idle_while_faulted', within_s=0.05).passed
    bad = recording([(1.0, 0), (4.08, 1), (5.0, 0)], faults=[FREEZE])
    result = one(bad, 'idle_while_faulted', within_s=0.1)
    assert not result.passed and result.marks == (5.0,)


def test_idle_while_faulted_on_the_engaged_gear() -> None:
    """A bus-off from 4 to 6 s: the controller commands idle at 4.01 s, but the command cannot
    reach the rig.  Judged on the engaged gear (rbla/truth), a rig that stays in the brake gear
    fails, one whose own fail-safe engages idle at 4.3 s passes a 0.35 s limit and fails 0.2 s;
    a gear that is not 'commanded' or 'engaged' is refused before a run."""
    from rbla_ros.errors import ConfigError
    from rbla_ros.scenario.checks import check_names

    bus_off = FaultWindow('f0 bus_off', 'bus_off', 'bus', 4.0, 6.0, 0)
    t = np.arange(0.0, 7.0, 0.005)
    for engaged, within, ok in ((np.where(t < 1.0, 1, 0), 0.35, False),
                                (np.where((t >= 1.0) & (t < 4.3), 0, 1), 0.35, True),
                                (np.where((t >= 1.0) & (t < 4.3), 0, 1), 0.2, False)):
        rec = recording([(1.0, 0), (4.01, 1)], faults=[bus_off])
        rec.truth.t, rec.truth.engaged = t, engaged.astype(float)
        assert one(rec, 'idle_while_faulted', within_s=0.05).passed  # the command was idle
        result = one(rec, 'idle_while_faulted', within_s=within, gear='engaged')
        assert result.passed is ok, result
    assert CheckSpec('idle_while_faulted', {'gear': 'engaged'}).label == (
        'idle_while_faulted(engaged)')
    with pytest.raises(ConfigError, match='checks.gear'):
        check_names([CheckSpec('idle_while_faulted', {'gear': 'sent'})])


def test_spring_limit_and_diagnostics_error() -> None:
    assert one(recording([], angle_max=4.8), 'spring_limit').passed
    assert not one(recording([], angle_max=4.9), 'spring_limit').passed  # strap stop 4.891 rad
    error = DiagnosticRecord(4.05, 'rbla_ros: /mode_controller', 2,
                             'fault detected: spring sensor: ...', {'detected_at_s': '4.1200'})
    rec = recording([], faults=[FREEZE], diags=[error])
    # The detection's own sample time (4.12 s) counts, not the status's stamp (4.05 s).
    assert one(rec, 'diagnostics_error', within_s=0.15, names='spring sensor').passed
    assert not one(rec, 'diagnostics_error', within_s=0.10, names='spring sensor').passed
    assert not one(rec, 'diagnostics_error', within_s=0.15, names='derailleur').passed


def test_energy_balance_of_a_constant_speed_crank() -> None:
    """At omega = 12 rad/s in the brake gear for 2 s the spring winds to 1.5 rad and stores
    k 1.5^2 / 2 = 13.71 J (k = 12.19 N·m/rad), and the drag takes 0.73 N·m x 24 rad = 17.52 J.
    A handle torque equal to the spring's reflected torque plus the drag, at constant speed,
    supplies exactly that; a handle that gives 10 % less fails."""
    k, w = 360.0 * 0.184 ** 2, 12.0
    t = np.linspace(0.0, 2.0, 401)
    theta = 0.0625 * w * t
    tau = k * theta
    drag = -0.73
    axle = -0.0625 * tau + drag
    handle = 0.0625 * tau + 0.73
    truth = Series(t=t, axle_speed=np.full(t.size, w), spring_angle=theta, spring_torque=tau,
                   axle_torque=axle, handle_torque=handle, engaged=np.zeros(t.size))
    assert one(Recording(truth=truth), 'energy_balance', tolerance=0.01).passed
    truth.handle_torque = 0.9 * handle
    assert not one(Recording(truth=truth), 'energy_balance', tolerance=0.01).passed


def test_frames_counted_and_never_acted_on() -> None:
    crc = FaultWindow('f0 bad_crc', 'bad_crc', 'bus', 2.0, 4.0, 50)
    bridge = DiagnosticRecord(5.0, 'rbla_ros: /can_bridge', 1, '50 frames dropped',
                              {'crc': '50', 'counter': '3'})
    rec = recording([], faults=[crc], diags=[bridge])
    assert one(rec, 'frames_counted', kind='crc').passed
    bridge.values['crc'] = '49'
    assert not one(rec, 'frames_counted', kind='crc').passed
    rec.measured = Series(t=rec.truth.t[:10], axle_speed=rec.truth.axle_speed[:10] + 0.004,
                          spring_angle=rec.truth.spring_angle[:10])
    assert one(rec, 'never_acted_on').passed  # within one 0.01 rad/s step of the truth
    rec.measured.spring_angle = rec.measured.spring_angle + 0.3
    assert not one(rec, 'never_acted_on').passed


def test_commands_refused_holds_the_refusals_to_what_the_other_sender_sent() -> None:
    """The stray node reports 22 commands sent; the plant 22 refused passes, 21 fails.  Over
    the bus the fault counts its own 28 frames; 20 + 6 refused is 26 of 28: 0.9 passes, 1.0
    fails."""
    stray = FaultWindow('f0 stray_commander', 'stray_commander', 'graph', 7.5, 8.9, 0)
    sent = DiagnosticRecord(9.0, 'rbla_ros: /stray_commander', 0, 'idle',
                            {'f0 stray_commander sent': '22'})
    plant = DiagnosticRecord(9.0, 'rbla_ros: /plant_emulator', 2, 'refusing',
                             {'refused_commands': '22'})
    rec = recording([], faults=[stray], diags=[sent, plant])
    assert one(rec, 'commands_refused').passed
    plant.values['refused_commands'] = '21'
    assert not one(rec, 'commands_refused').passed
    bus = FaultWindow('f0 second_sender', 'second_sender', 'bus', 7.5, 8.9, 28)
    port = DiagnosticRecord(9.0, 'rbla_ros: /plant_emulator', 2, 'rig CAN',
                            {'can_second_sender': '20', 'can_contested': '6'})
    rec = recording([], faults=[bus], diags=[port])
    keys = ['can_second_sender', 'can_contested']
    assert one(rec, 'commands_refused', key=keys, min_fraction=0.9).passed
    assert not one(rec, 'commands_refused', key=keys, min_fraction=1.0).passed
    assert not one(recording([], faults=[FREEZE]), 'commands_refused').passed  # no sender


def test_the_reports_and_the_comparison(tmp_path: Path) -> None:
    a = [report.Outcome('s1', 'd', [CheckResult('spring_limit', True, 'ok')], 3.0),
         report.Outcome('s2', 'd', [CheckResult('spring_limit', False, 'over')], 4.0)]
    b = [report.Outcome('s1', 'd', [CheckResult('spring_limit', False, 'over')], 3.0),
         report.Outcome('s2', 'd', [CheckResult('spring_limit', False, 'over')], 4.0)]
    table = report.summary_table(a)
    assert 's1' in table and 'FAIL' in table and '1 of 2 scenarios passed' in table
    # junit.xml, read by junitparser (not this project's code): one case per check, named by
    # its scenario.  s3 has two failed checks of three: two failures, not one; s4 did not run.
    from junitparser import Error, Failure, JUnitXml

    c = [report.Outcome('s3', 'd', [CheckResult('spring_limit', False, 'over'),
                                    CheckResult('idle_while_faulted', False, 'brake at 2.1 s'),
                                    CheckResult('diagnostics_error', True, 'ok')], 5.0),
         report.Outcome('s4', 'd', [], 1.0, error='plant exited 2')]
    (tmp_path / 'junit.xml').write_text(report.junit_xml(a + c), encoding='utf-8')
    xml = JUnitXml.fromfile(str(tmp_path / 'junit.xml'))
    cases = [(case.classname, case.name, [type(r).__name__ for r in case.result])
             for suite in xml for case in suite]
    assert cases == [('s1', 'spring_limit', []), ('s2', 'spring_limit', ['Failure']),
                     ('s3', 'spring_limit', ['Failure']),
                     ('s3', 'idle_while_faulted', ['Failure']), ('s3', 'diagnostics_error', []),
                     ('s4', 'run', ['Error'])]
    failed = sum(isinstance(r, Failure) for suite in xml for case in suite for r in case.result)
    errors = sum(isinstance(r, Error) for suite in xml for case in suite for r in case.result)
    # The file's own counts agree with its cases, at the root and per scenario.
    assert (xml.tests, xml.failures, xml.errors) == (6, failed, errors) == (6, 3, 1)
    assert [(s.name, s.tests, s.failures) for s in xml] == [
        ('s1', 1, 0), ('s2', 1, 1), ('s3', 3, 2), ('s4', 1, 0)]
    report.save(a, tmp_path / 'a.json', label='A')
    report.save(b, tmp_path / 'b.json', label='B')
    result = report.compare(tmp_path / 'a.json', tmp_path / 'b.json')
    assert result.changes[0] == 's1: PASS in A, FAIL in B' and len(result.changes) == 2
    assert report.compare(tmp_path / 'a.json', tmp_path / 'a.json').changes == []
    report.save(a[:1], tmp_path / 'c.json', label='C')
    only = report.compare(tmp_path / 'a.json', tmp_path / 'c.json')
    assert only.changes == [] and only.lines() == ['only in A: s2']
    with pytest.raises(ConfigError):
        report.load(tmp_path / 'missing.json')
