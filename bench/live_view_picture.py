"""A picture of the live view: what Foxglove's own client decoded from a live HIL run.

    python bench/live_view_picture.py [SCENARIO=config/scenarios/spring_angle_freeze_braking.yaml]
                                      [PNG=docs/img/live_view.png]

Runs ``rbla_hil run SCENARIO --live`` and, beside it, test/live_client/client.js (Foxglove's
``@foxglove/ws-protocol`` and ``@foxglove/rosmsg2-serialization``, nothing of this project)
subscribed to every topic of config/foxglove/rig_layout.json, for the whole run.  It then
draws what the client decoded, panel for panel as the layout arranges them (the gears
commanded and engaged, the spring angle and the axle speed true and sensed, the controller's
mode and the faults, the last diagnostics of each node), on the server's log time, and prints
the client's own summary lines.

A browser is not used: docs/live-view.md says why the Lichtblick web build cannot be had here.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import tempfile

from common import free_port, layout_topics, ROOT  # also: DDS on loopback, a ROS domain

from rbla_ros.live.layout import read_layout

LAYOUT = ROOT / 'config' / 'foxglove' / 'rig_layout.json'
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def run(scenario: Path, out: Path) -> dict[str, list[dict[str, object]]]:
    """The run and the client beside it; what the client decoded, by topic."""
    port = free_port()
    hil = subprocess.Popen([sys.executable, '-m', 'rbla_ros.apps.hil', 'run', str(scenario),
                            '--live', '--live-port', str(port), '--out', str(out / 'run')],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = subprocess.run(
        ['node', str(ROOT / 'test' / 'live_client' / 'client.js'), '--url',
         f'ws://127.0.0.1:{port}', '--topics', ','.join(layout_topics()), '--seconds', '600',
         '--out', str(out / 'decoded.json'), '--connect-timeout', '60'],
        capture_output=True, text=True, timeout=900)
    hil_out = hil.communicate(timeout=900)[0]
    print(hil_out.strip())
    print(client.stdout.strip())
    if client.returncode != 0:
        raise SystemExit(f'the client failed: {client.stdout}{client.stderr}')
    return json.loads((out / 'decoded.json').read_text(encoding='utf-8'))['got']  # type: ignore[no-any-return]


def draw(got: dict[str, list[dict[str, object]]], png: Path, title: str) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    # One time axis, the stamps' (model time: wall time in a wall-time run, sim time in
    # lock-step): a message without a header is placed by its log time on the joint_states'
    # log time -> stamp line.
    js = got['/joint_states']
    logs = np.array([int(str(m['log_ns'])) for m in js], dtype=float)
    stamps = np.array([int(str(m['stamp_ns'])) for m in js], dtype=float)
    t0 = stamps[0]

    def when(m: dict[str, object]) -> float:
        if 'stamp_ns' in m:
            return (int(str(m['stamp_ns'])) - t0) * 1e-9
        return float(np.interp(int(str(m['log_ns'])), logs, stamps) - t0) * 1e-9

    end = (stamps[-1] - t0) * 1e-9

    def series(topic: str, pick: object, held: bool = False) -> tuple[list[float], list[float]]:
        """Times and values; ``held``: a latched value holds to the end of the run."""
        msgs = got.get(topic, [])
        t, v = [when(m) for m in msgs], [pick(m) for m in msgs]  # type: ignore[operator]
        return (t + [end], v + v[-1:]) if held and v else (t, v)

    layout = read_layout(LAYOUT)['configById']
    fig = plt.figure(figsize=(15, 8.5))
    grid = fig.add_gridspec(3, 2, width_ratios=[1.4, 1], hspace=0.45, wspace=0.18)
    gears = fig.add_subplot(grid[0, 0])
    gears.step(*series('/derailleur/gear', lambda m: m['data'], held=True), where='post',
               label='commanded (derailleur/gear)')
    gears.step(*series('/derailleur/engaged', lambda m: m['data'], held=True), where='post',
               label='engaged (derailleur/engaged)', linestyle='--')
    gears.set_yticks([0, 1, 2], ['0 brake', '1 idle', '2 launch'])
    gears.set_title(layout['Plot!gears']['title'])
    spring = fig.add_subplot(grid[1, 0], sharex=gears)
    spring.plot(*series('/rbla/truth', lambda m: m['position'][1]), label='true (rbla/truth)')
    spring.plot(*series('/joint_states', lambda m: m['position'][1]),
                label='sensed (joint_states)', linestyle='--')
    spring.set_title(layout['Plot!spring']['title'])
    axle = fig.add_subplot(grid[2, 0], sharex=gears)
    axle.plot(*series('/rbla/truth', lambda m: m['velocity'][0]), label='true (rbla/truth)')
    axle.plot(*series('/joint_states', lambda m: m['velocity'][0]),
              label='sensed (joint_states)', linestyle='--')
    axle.set_title(layout['Plot!axle']['title'])
    axle.set_xlabel('time [s] from the first joint_states sample (its stamps; a message '
                    'without a header at its receive time)')
    for ax in (gears, spring, axle):
        ax.legend(loc='upper right', fontsize=8)
        ax.grid(alpha=0.3)
    states = fig.add_subplot(grid[0, 1], sharex=gears)
    t, mode = series('/rbla/mode', lambda m: str(m['data']).split()[0], held=True)
    names = sorted(set(mode))
    states.step(t, [names.index(x) for x in mode], where='post', label='rbla/mode')
    for k, m in enumerate(got.get('/rbla/faults', [])):
        for s in m['status']:  # type: ignore[union-attr]
            at = when(m)
            states.annotate(f"{s['name']}: {s['message']}", (at, -0.6 - 0.35 * (k % 3)),
                            fontsize=7, color='C3' if s['message'] == 'active' else 'C2')
            states.axvline(at, color='C3', alpha=0.3)
    states.set_yticks(range(len(names)), names)
    states.set_ylim(-1.7, len(names) - 0.5)
    states.set_title(layout['StateTransitions!modes']['title'])
    table = fig.add_subplot(grid[1:, 1])
    table.axis('off')
    last: dict[str, tuple[int, str]] = {}
    for m in got.get('/diagnostics', []):
        for s in m['status']:  # type: ignore[union-attr]
            last[str(s['name']).removeprefix('rbla_ros: ')] = (int(s['level']), str(s['message']))
    rows = [[name, LEVELS.get(level, str(level)), message[:58]]
            for name, (level, message) in sorted(last.items())]
    if rows:
        cells = table.table(cellText=rows, colLabels=['node', 'level', 'message (last)'],
                            loc='upper center', colWidths=[0.26, 0.1, 0.74], cellLoc='left')
        cells.auto_set_font_size(False)
        cells.set_fontsize(7)
    table.set_title(layout['DiagnosticSummary!diagnostics']['title'] + ' (/diagnostics)')
    counts = ', '.join(f'{t} {len(m)}' for t, m in got.items())
    fig.suptitle(f"{title}\nwhat Foxglove's client decoded, live: {counts}", fontsize=10)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=90)
    print(f'picture: {png}')


def main() -> int:
    scenario = Path(sys.argv[1] if len(sys.argv) > 1 else
                    ROOT / 'config' / 'scenarios' / 'spring_angle_freeze_braking.yaml')
    png = Path(sys.argv[2] if len(sys.argv) > 2 else ROOT / 'docs' / 'img' / 'live_view.png')
    got = run(scenario, Path(tempfile.mkdtemp()))
    draw(got, png, f'rbla_hil run {scenario.name} --live')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
