"""A scenario run's plot: gears, spring angle, axle speed; faults shaded, failures marked."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from rbla_ros.scenario.checks import CheckResult  # noqa: E402
from rbla_ros.scenario.recording import Recording  # noqa: E402

#: Shade of each fault class.
COLOURS = {'sensor': 'tab:orange', 'derailleur': 'tab:purple', 'mechanism': 'tab:brown',
           'bus': 'tab:cyan'}


def plot_run(rec: Recording, results: Sequence[CheckResult], path: Path, *, title: str,
             duration_s: float) -> Path:
    """Write the three-panel plot of a run to ``path`` (PNG) and return it."""
    fig, (gears, spring, axle) = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    if rec.commands:
        t = [0.0] + [c[0] for c in rec.commands] + [duration_s]
        g = [rec.commands[0][1]] + [c[1] for c in rec.commands] + [rec.commands[-1][1]]
        gears.step(t, g, where='post', label='commanded')
    if len(rec.truth):
        gears.plot(rec.truth.t, rec.truth.engaged, '--', label='engaged')
        spring.plot(rec.truth.t, rec.truth.spring_angle, label='true')
        axle.plot(rec.truth.t, rec.truth.axle_speed, label='true')
    if len(rec.measured):
        spring.plot(rec.measured.t, rec.measured.spring_angle, '.', markersize=2,
                    label='sensor')
        axle.plot(rec.measured.t, rec.measured.axle_speed, '.', markersize=2, label='sensor')
    end = duration_s
    for w in rec.faults:
        for ax in (gears, spring, axle):
            ax.axvspan(w.start_s, min(w.end_s, end), color=COLOURS.get(w.fault_class, 'grey'),
                       alpha=0.2, label=w.label if ax is gears else None)
    for r in results:
        if r.passed:
            continue
        for i, mark in enumerate(r.marks):
            for ax in (gears, spring, axle):
                ax.axvline(mark, color='red', linewidth=1.0)
            if i == 0:
                gears.annotate(f'FAIL {r.label}', (mark, 0.0), color='red', fontsize=7,
                               rotation=90, va='bottom')
    gears.set_ylabel('gear')
    spring.set_ylabel('spring angle [rad]')
    axle.set_ylabel('axle speed [rad/s]')
    axle.set_xlabel('model time [s]')
    for ax in (gears, spring, axle):
        ax.legend(fontsize=7, loc='upper right')
        ax.grid(alpha=0.3)
    gears.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
