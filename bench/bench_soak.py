"""Soak of the rig graph at 1 kHz (default 10 minutes; run only from here, never in CI).

Run: .venv/bin/python bench/bench_soak.py [seconds=600]

plant_emulator (rig, timing: wall, the operator profile looping) and mode_controller run as two
processes.  Reported at the end:
* dropped messages: joint_states stamps missing from what the controller received (it counts
  gaps in the t0 + n/rate_hz stamp sequence; the plant publishes every step, catch-up steps
  included), and the plant's and controller's totals;
* missed deadlines of the plant's 1 kHz loop, and its period-error p99 over the whole run;
* RSS of each node at 60 s and at the end, and the growth between;
* the controller's supervision findings over the whole healthy run (``detections``).
Targets: 0 drops, RSS growth under 5 MB per node, no finding (issue 19: the sensors'
disagreement must not fire in a 10-minute healthy wall-time run).
"""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from common import DiagnosticsReader, ROOT, rss_kib

from rbla_ros.apps.processes import node_command


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 600.0
    out = Path(tempfile.mkdtemp(prefix='soak_'))
    rig = str(ROOT / 'config' / 'rig.yaml')
    overrides = {'profile.loop': True, 'diagnostics_period_s': 1.0}
    reader = DiagnosticsReader()
    logs = {name: open(out / f'{name}.log', 'wb') for name in ('controller', 'plant')}  # noqa
    controller = subprocess.Popen(node_command('mode_controller', params_file=rig,
                                               scratch_dir=out / 'c'),
                                  stdout=logs['controller'], stderr=subprocess.STDOUT)
    plant = subprocess.Popen(node_command('plant_emulator', params_file=rig, overrides=overrides,
                                          scratch_dir=out / 'p'),
                             stdout=logs['plant'], stderr=subprocess.STDOUT)
    procs = {'plant_emulator': plant, 'mode_controller': controller}
    try:
        reader.spin(60.0)
        early = {n: rss_kib(p.pid)[0] for n, p in procs.items()}
        end = time.monotonic() + max(seconds - 60.0, 0.0)
        while time.monotonic() < end:
            reader.spin(min(30.0, end - time.monotonic()))
            d = reader.find('plant_emulator')
            print(f"  t={d.get('model_time_s', '?')} s  missed {d.get('missed_deadlines')}  "
                  f"p99 {d.get('period_error_p99_us')} us", flush=True)
        late = {n: rss_kib(p.pid)[0] for n, p in procs.items()}
        peak = {n: rss_kib(p.pid)[1] for n, p in procs.items()}
        reader.spin(1.5)
        plant_diag = dict(reader.find('plant_emulator'))
        plant.send_signal(signal.SIGINT)
        plant.wait(30)
        reader.spin(2.0)  # the controller reports its counts when the stream goes stale
        ctl = reader.find('mode_controller')
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                p.wait(30)
        reader.close()
    print(f'soak {seconds:g} s of the rig graph at 1 kHz:')
    print(f"  joint_states missing at the controller: {ctl['missing_samples']} (gaps in the "
          f"stamp sequence; received {ctl['samples']}, and the plant had published "
          f"{plant_diag['published_states']} at its last report, 3.5 s before)")
    print(f"  plant loop: missed deadlines {plant_diag['missed_deadlines']}, skipped steps "
          f"{plant_diag['skipped_steps']}, period error p50 {plant_diag['period_error_p50_us']}"
          f" us, p99 {plant_diag['period_error_p99_us']} us, max "
          f"{plant_diag['period_error_max_us']} us over {plant_diag['period_samples']} ticks")
    print(f"  controller findings (supervision, healthy run): {ctl.get('detections', '?')}; "
          f"stale streams {ctl.get('stale_streams')}, own overruns {ctl.get('own_overruns')}, "
          f"host stalls {ctl.get('host_stalls')}")
    for name in procs:
        growth = (late[name] - early[name]) / 1024
        print(f'  {name}: RSS at 60 s {early[name] / 1024:.1f} MiB, at the end '
              f'{late[name] / 1024:.1f} MiB (growth {growth:+.2f} MiB), peak '
              f'{peak[name] / 1024:.1f} MiB')


if __name__ == '__main__':
    main()
