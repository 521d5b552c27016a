"""The checks a scenario run must pass, evaluated offline from its recording (pure).

Each check is a function of the :class:`~.recording.Recording` and the run's
:class:`CheckContext`, and returns a :class:`CheckResult`: passed or not, a one-line reading
of the evidence, and the model times a plot marks when it failed.  Where a check is about
faults, ``faults:`` narrows it to some fault kinds or classes (default: every fault of the
scenario that is not a bus fault, or every fault for the bus checks).

``spring_limit``
    The true spring angle never passes ``limit_rad`` (default: the strap's stop on the rig,
    theta_smax on the sedan), and the plant counted no stop (``limit_events`` 0).
``idle_while_faulted``
    From ``within_s`` after each fault starts until it ends, the commanded gear is the idle
    gear: the controller reacts in time and neither brakes nor launches while faulted.  With
    ``gear: engaged`` it judges the gear the rig engaged (``rbla/truth``) instead: a command
    that cannot reach the rig (a bus-off) leaves the commanded gear idle and the rig braking.
``diagnostics_error``
    Within ``within_s`` of each fault's start, the controller's /diagnostics is ERROR with a
    message that contains ``names`` (case-insensitive): the fault is reported and named.  The
    time is the detection's own sample time (``detected_at_s``) where the status gives it.
``diagnostics_level``
    Within ``within_s`` of each fault's start, a status of ``node`` reaches ``level`` (WARN or
    ERROR) or worse.
``frames_counted``
    The controller-side receiver's drop count of ``kind`` (crc, counter, unknown_id, ...) is at
    least ``min_fraction`` of the frames the fault changed, and none of those frames reached
    the controller: every sample it published while the fault was active is true at its own
    stamp (as ``never_acted_on`` judges it).
``never_acted_on``
    Every joint_states sample the receiver published is one the rig sent at that time: its
    axle speed and spring angle are within one DBC step of those of a true sample stamped
    within one sample period of its own stamp.  The bus faults make every frame a receiver
    must drop carry values no true sample had at its time (``faults.bus``), so one that got
    through shows here.
``commands_refused``
    Each matching fault's other sender (``stray_commander``, ``second_sender``) was refused:
    ``node``'s count ``key`` (default the plant's ``refused_commands``; a list is summed) is at
    least ``min_fraction`` of what the faults sent, and more than none.  A graph fault's node
    reports what it sent on /diagnostics (``<label> sent``); a bus fault counts its own frames
    (``affected``).
``energy_balance`` (rig)
    On every stretch without a fault, the handle's work equals the change in kinetic and spring
    energy plus the drag's work, within ``tolerance`` of the largest term:
    ``int(tau_h w dt) = d(J w^2 / 2) + int(tau_s dtheta_s) - int(tau_drag w dt)`` with
    ``tau_drag = tau_axle + rate(gear) tau_s`` (the axle effort is the spring's reaction plus
    the drag), trapezoids between samples.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np

from rbla_ros.errors import ConfigError
from rbla_ros.scenario.recording import DiagnosticRecord, FaultWindow, Recording, Series
from rbla_ros.scenario.scenario import CheckSpec

#: Diagnostic levels, as diagnostic_msgs/DiagnosticStatus numbers them.
LEVELS = {'OK': 0, 'WARN': 1, 'ERROR': 2, 'STALE': 3}
BUS_CHECKS = frozenset({'frames_counted', 'never_acted_on'})
#: The kinds whose other sender sends gear commands, and what reports how many it sent.
SENDERS = {'stray_commander': 'stray_commander', 'second_sender': ''}


@dataclass(frozen=True)
class CheckContext:
    """What the checks need to know about the run's model and bus.

    Attributes:
        model: rig or sedan.
        idle_gear: the gear index of idle.
        limit_rad: the spring's hard limit (the strap's stop, or theta_smax) [rad].
        inertia_kg_m2: the rig's lumped axle inertia (energy balance).
        spring_rates: spring rate of each gear [rad/rad].
        axle_speed_step: the DBC's AxleSpeed scale [rad/s] (never_acted_on).
        spring_angle_step: the DBC's SpringAngle scale [rad].
        sample_period_s: the sensor period: how far from a sample's stamp its truth may lie.

    """

    model: str
    idle_gear: int
    limit_rad: float
    inertia_kg_m2: float = 0.0
    spring_rates: tuple[float, ...] = ()
    axle_speed_step: float = 0.01
    spring_angle_step: float = 0.0002
    sample_period_s: float = 0.005


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check on one run."""

    label: str
    passed: bool
    detail: str
    marks: tuple[float, ...] = field(default_factory=tuple)


def _windows(rec: Recording, spec: CheckSpec) -> list[FaultWindow]:
    wanted = spec.params.get('faults')
    if wanted is None:
        if spec.check in BUS_CHECKS:
            return list(rec.faults)
        return [f for f in rec.faults if f.fault_class != 'bus'] or list(rec.faults)
    names = {wanted} if isinstance(wanted, str) else set(wanted)
    return [f for f in rec.faults if f.kind in names or f.fault_class in names]


def _float(spec: CheckSpec, key: str, default: float) -> float:
    value = spec.params.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{spec.check}.{key}', f'must be a number, got {value!r}')
    return float(value)


def spring_limit(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    limit = _float(spec, 'limit_rad', ctx.limit_rad)
    angle = rec.truth.spring_angle
    if not len(angle):
        return CheckResult(spec.label, False, 'no rbla/truth samples recorded')
    worst = float(np.max(angle))
    events = int(rec.last_values('plant_emulator').get('limit_events', '0'))
    over = rec.truth.t[angle >= limit - 1e-9]  # at the stop, or past it
    ok = worst <= limit and events == 0
    return CheckResult(spec.label, ok, f'max spring angle {worst:.4f} rad (limit {limit:.4f}), '
                       f'{events} stops', tuple(float(t) for t in over[:1]))


def idle_while_faulted(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    within = _float(spec, 'within_s', 0.1)
    windows = _windows(rec, spec)
    if not windows:
        return CheckResult(spec.label, False, 'no matching fault was injected')
    if spec.params.get('gear', 'commanded') == 'engaged':
        return _engaged_idle(rec, ctx, spec, windows, within)
    bad: list[str] = []
    marks: list[float] = []
    worst = 0.0
    for w in windows:
        end = min(w.end_s, _last_time(rec))
        gear = rec.gear_at(w.start_s, ctx.idle_gear)
        first_idle = w.start_s if gear == ctx.idle_gear else math.inf
        for t, g in rec.commands:
            if t <= w.start_s:
                continue
            if t >= end:
                break
            if g == ctx.idle_gear and math.isinf(first_idle):
                first_idle = t
            elif g != ctx.idle_gear and t >= w.start_s + within:
                if not bad or not bad[-1].startswith(w.label):
                    bad.append(f'{w.label}: gear {g} at {t:.3f} s')
                    marks.append(t)  # the first command of the window that breaks the rule
        if first_idle - w.start_s > within:
            bad.append(f'{w.label}: not idle within {within:g} s')
            marks.append(w.start_s + within)
        elif math.isfinite(first_idle):
            worst = max(worst, first_idle - w.start_s)
    if bad:
        return CheckResult(spec.label, False, '; '.join(bad[:3]), tuple(marks[:5]))
    return CheckResult(spec.label, True, f'idle within {worst * 1e3:.0f} ms of {len(windows)} '
                       f'fault(s), and held')


def _engaged_idle(rec: Recording, ctx: CheckContext, spec: CheckSpec,
                  windows: list[FaultWindow], within: float) -> CheckResult:
    """``idle_while_faulted`` on the gear the rig engaged (its truth), not the one commanded."""
    truth = rec.truth
    if not len(truth) or not len(truth.engaged):
        return CheckResult(spec.label, False, 'no engaged gear in rbla/truth')
    bad, marks = [], []
    for w in windows:
        end = min(w.end_s, _last_time(rec))
        judged = (truth.t >= w.start_s + within) & (truth.t < end)
        wrong = judged & (np.round(truth.engaged).astype(int) != ctx.idle_gear)
        if np.any(wrong):
            i = int(np.argmax(wrong))
            t = float(truth.t[i])
            bad.append(f'{w.label}: gear {int(round(truth.engaged[i]))} engaged at {t:.3f} s')
            marks.append(t)
    if bad:
        return CheckResult(spec.label, False, '; '.join(bad[:3]), tuple(marks[:5]))
    return CheckResult(spec.label, True, f'the rig engaged idle within {within:g} s of '
                       f'{len(windows)} fault(s), and held it')


def _last_time(rec: Recording) -> float:
    return float(rec.truth.t[-1]) if len(rec.truth) else math.inf


def _status_time(rec: Recording, d: DiagnosticRecord) -> float:
    at = d.values.get('detected_at_s', 'none')
    if at not in ('none', ''):
        return float(at) - rec.t0_ns * 1e-9
    return float(d.t_s)


def diagnostics_error(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    del ctx
    within = _float(spec, 'within_s', 0.2)
    names = str(spec.params.get('names', '')).lower()
    node = str(spec.params.get('node', 'mode_controller'))
    windows = _windows(rec, spec)
    if not windows:
        return CheckResult(spec.label, False, 'no matching fault was injected')
    errors = [d for d in rec.diagnostics if node in d.node and d.level >= LEVELS['ERROR']
              and names in d.message.lower()]
    bad, delays = [], []
    for w in windows:
        times = [_status_time(rec, d) for d in errors]
        hits = [t - w.start_s for t in times if w.start_s <= t <= w.start_s + within]
        if hits:
            delays.append(min(hits))
        else:
            bad.append(w)
    if bad:
        seen = sorted({d.message for d in rec.diagnostics if node in d.node and d.level >= 2})
        return CheckResult(spec.label, False, f'no ERROR naming {names!r} within {within:g} s '
                           f'of {", ".join(w.label for w in bad)} (ERRORs seen: '
                           f'{"; ".join(seen[:2]) or "none"})',
                           tuple(w.start_s + within for w in bad))
    return CheckResult(spec.label, True, f'ERROR naming {names!r} {max(delays) * 1e3:.0f} ms '
                       'after the fault at worst')


def diagnostics_level(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    del ctx
    within = _float(spec, 'within_s', 0.5)
    node = str(spec.params.get('node', 'mode_controller'))
    level_name = str(spec.params.get('level', 'WARN'))
    if level_name not in LEVELS:
        raise ConfigError(f'{spec.check}.level', f'{level_name!r} is not one of '
                          f'{", ".join(LEVELS)}')
    level = LEVELS[level_name]
    windows = _windows(rec, spec)
    if not windows:
        return CheckResult(spec.label, False, 'no matching fault was injected')
    bad = []
    for w in windows:
        if not any(node in d.node and d.level >= level
                   and w.start_s <= d.t_s <= w.start_s + within for d in rec.diagnostics):
            bad.append(w)
    if bad:
        return CheckResult(spec.label, False, f'{node} not {level_name} within {within:g} s of '
                           f'{", ".join(w.label for w in bad)}',
                           tuple(w.start_s + within for w in bad))
    return CheckResult(spec.label, True, f'{node} {level_name} within {within:g} s of '
                       f'{len(windows)} fault(s)')


def frames_counted(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    kind = str(spec.params.get('kind', 'crc'))
    node = str(spec.params.get('node', 'can_bridge'))
    fraction = _float(spec, 'min_fraction', 1.0)
    windows = _windows(rec, spec)
    injected = sum(w.affected for w in windows)
    values = rec.last_values(node)
    if kind not in values:
        return CheckResult(spec.label, False, f'{node} reported no {kind!r} count')
    counted = int(values[kind])
    text = f'{counted} {kind} drops counted by {node}, {injected} frames injected'
    if not (injected > 0 and counted >= fraction * injected):
        return CheckResult(spec.label, False, text)
    seen = rec.measured
    during = np.zeros(len(seen), dtype=bool)
    for w in windows:
        during |= (seen.t >= w.start_s) & (seen.t < w.end_s)
    stray = [i for i in _strays(rec, ctx) if during[i]]
    if stray:
        return CheckResult(spec.label, False, f'{text}, but {len(stray)} published samples '
                           f'the rig never sent then (first at {seen.t[stray[0]]:.3f} s)',
                           tuple(float(seen.t[j]) for j in stray[:3]))
    return CheckResult(spec.label, True, f'{text}; none reached the controller')


def commands_refused(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    del ctx
    node = str(spec.params.get('node', 'plant_emulator'))
    keys = spec.params.get('key', 'refused_commands')
    keys = [str(keys)] if isinstance(keys, str) else [str(k) for k in keys]
    fraction = _float(spec, 'min_fraction', 1.0)
    windows = [w for w in _windows(rec, spec) if w.kind in SENDERS]
    if not windows:
        return CheckResult(spec.label, False, 'no stray_commander or second_sender fault')
    sent = 0
    for w in windows:
        reporter = SENDERS[w.kind]
        sent += (int(rec.last_values(reporter).get(f'{w.label} sent', '0')) if reporter
                 else w.affected)
    values = rec.last_values(node)
    missing = [k for k in keys if k not in values]
    if missing:
        return CheckResult(spec.label, False, f'{node} reported no {missing[0]!r} count')
    refused = sum(int(values[k]) for k in keys)
    text = (f'{refused} commands refused ({" + ".join(keys)} of {node}), {sent} sent by the '
            'other sender')
    return CheckResult(spec.label, sent > 0 and refused >= fraction * sent, text)


def _strays(rec: Recording, ctx: CheckContext) -> list[int]:
    """Indices of the published samples that no true sample within one period matches."""
    truth, seen = rec.truth, rec.measured
    order = np.argsort(truth.t, kind='stable')
    tt = truth.t[order]
    ts = np.round(truth.axle_speed[order] / ctx.axle_speed_step).astype(np.int64)
    ta = np.round(truth.spring_angle[order] / ctx.spring_angle_step).astype(np.int64)
    ms = np.round(seen.axle_speed / ctx.axle_speed_step).astype(np.int64)
    ma = np.round(seen.spring_angle / ctx.spring_angle_step).astype(np.int64)
    slack = ctx.sample_period_s + 1e-6
    lo = np.searchsorted(tt, seen.t - slack, side='left')
    hi = np.searchsorted(tt, seen.t + slack, side='right')
    stray = []
    for i in range(len(seen)):
        a, b = lo[i], hi[i]
        if not np.any((np.abs(ts[a:b] - ms[i]) <= 1) & (np.abs(ta[a:b] - ma[i]) <= 1)):
            stray.append(i)
    return stray


def never_acted_on(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    del spec
    truth, seen = rec.truth, rec.measured
    if not len(seen) or not len(truth):
        return CheckResult('never_acted_on', False, 'no joint_states or no rbla/truth recorded')
    stray = _strays(rec, ctx)
    if stray:
        i = stray[0]
        return CheckResult('never_acted_on', False, f'{len(stray)} of {len(seen)} samples the '
                           f'rig never sent at their time (first at {seen.t[i]:.3f} s: '
                           f'{seen.axle_speed[i]:g} rad/s, {seen.spring_angle[i]:g} rad)',
                           tuple(float(seen.t[j]) for j in stray[:3]))
    return CheckResult('never_acted_on', True, f'all {len(seen)} samples were sent by the rig '
                       f'at their time (within {ctx.sample_period_s * 1e3:g} ms)')


def energy_balance(rec: Recording, ctx: CheckContext, spec: CheckSpec) -> CheckResult:
    """See the module docstring."""
    if ctx.model != 'rig':
        raise ConfigError('energy_balance', 'needs the rig (the sedan reports rbla/energy)')
    tolerance = _float(spec, 'tolerance', 0.03)
    margin = _float(spec, 'margin_s', 0.5)
    s = rec.truth
    if len(s) < 3:
        return CheckResult(spec.label, False, 'too few rbla/truth samples')
    healthy = np.ones(len(s), dtype=bool)
    for w in rec.faults:
        healthy &= ~((s.t >= w.start_s - margin) & (s.t <= w.end_s + margin))
    worst, stretches, marks = 0.0, 0, []
    for lo, hi in _runs(healthy):
        if hi - lo < 3:
            continue
        residual, scale = _balance(s, ctx, lo, hi)
        stretches += 1
        if scale > 1e-3:
            worst = max(worst, abs(residual) / scale)
            if abs(residual) > tolerance * scale:
                marks.append(float(s.t[lo]))
    if not stretches:
        return CheckResult(spec.label, False, 'no healthy stretch to balance')
    return CheckResult(spec.label, not marks, f'worst residual {worst * 100:.2f} % of the '
                       f'largest term over {stretches} healthy stretch(es) (tolerance '
                       f'{tolerance * 100:g} %)', tuple(marks))


def _runs(mask: np.ndarray[Any, Any]) -> list[tuple[int, int]]:
    out, start = [], None
    for i, m in enumerate(mask.tolist()):
        if m and start is None:
            start = i
        elif not m and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(mask)))
    return out


def _balance(s: Series, ctx: CheckContext, lo: int, hi: int) -> tuple[float, float]:
    t, w = s.t[lo:hi], s.axle_speed[lo:hi]
    dt = np.diff(t)
    gear = np.clip(s.engaged[lo:hi].astype(np.int64), 0, len(ctx.spring_rates) - 1)
    rates = np.asarray(ctx.spring_rates)[gear]
    drag = s.axle_torque[lo:hi] + rates * s.spring_torque[lo:hi]
    handle = float(np.sum(0.5 * (s.handle_torque[lo:hi][1:] * w[1:]
                                 + s.handle_torque[lo:hi][:-1] * w[:-1]) * dt))
    kinetic = 0.5 * ctx.inertia_kg_m2 * float(w[-1] ** 2 - w[0] ** 2)
    tau, theta = s.spring_torque[lo:hi], s.spring_angle[lo:hi]
    spring = float(np.sum(0.5 * (tau[1:] + tau[:-1]) * np.diff(theta)))
    drag_work = -float(np.sum(0.5 * (drag[1:] * w[1:] + drag[:-1] * w[:-1]) * dt))
    residual = handle - kinetic - spring - drag_work
    return residual, max(abs(handle), abs(kinetic), abs(spring), abs(drag_work))


CHECKS: dict[str, Callable[[Recording, CheckContext, CheckSpec], CheckResult]] = {
    'commands_refused': commands_refused,
    'spring_limit': spring_limit,
    'idle_while_faulted': idle_while_faulted,
    'diagnostics_error': diagnostics_error,
    'diagnostics_level': diagnostics_level,
    'frames_counted': frames_counted,
    'never_acted_on': never_acted_on,
    'energy_balance': energy_balance,
}


def check_names(specs: Sequence[CheckSpec]) -> None:
    """Refuse an unknown check before a run starts.

    Raises:
        ConfigError: naming the check.

    """
    for spec in specs:
        if spec.check not in CHECKS:
            raise ConfigError('checks', f'{spec.check!r} is not one of {", ".join(CHECKS)}')
        gear = spec.params.get('gear', 'commanded')
        if spec.check == 'idle_while_faulted' and gear not in ('commanded', 'engaged'):
            raise ConfigError('checks.gear', f"{gear!r} is not 'commanded' or 'engaged'")


def evaluate(rec: Recording, ctx: CheckContext, specs: Sequence[CheckSpec]) -> list[CheckResult]:
    """Every check of a scenario on its recording, in order.

    Raises:
        ConfigError: naming a check or one of its parameters that is wrong.

    """
    check_names(specs)
    return [CHECKS[spec.check](rec, ctx, spec) for spec in specs]
