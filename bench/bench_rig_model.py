"""Steps per second of the core rig model, against a bare Euler loop of the same ODE.

Run: .venv/bin/python bench/bench_rig_model.py [seconds_of_model_time]

The baseline is the smallest loop that integrates the rig's axle in the launch gear (spring and
drag, no limits, no shifts, no bookkeeping), run in the same process right after; the ratio shows
what RK4, the limits and the derailleur state machine cost per step.  This is the ceiling that a
1 kHz plant loop or a lock-step run can reach in one Python process.
"""

from __future__ import annotations

import sys
import time

from rbla_ros.model.rig import Drive, RigModel
from rbla_ros.params.specs import build_rig, defaults, PLANT_PARAMS

#: A steady handle torque above the drag, so the axle never comes to rest (no cheap path).
HANDLE_NM = 1.0


def core(steps: int) -> float:
    cfg = build_rig({**defaults(PLANT_PARAMS), 'spring_stiffness_n_per_mm': 1.44})
    model = RigModel(cfg, initial_gear=cfg.transmission.launch_gear)
    model.spring_angle_rad = 4.5
    t0 = time.perf_counter()
    for _ in range(steps):
        model.advance(1e-3, Drive.TORQUE, HANDLE_NM)
    return time.perf_counter() - t0


def baseline(steps: int) -> float:
    k, g, j, drag, dt = 1440.0 * 0.184 ** 2, -1.0 / 16, 0.15, 0.73, 1e-3
    theta, omega = 4.5, 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        torque = HANDLE_NM - g * k * max(theta, 0.0) - (drag if omega > 0 else 0.0)
        omega += torque / j * dt
        theta += g * omega * dt
    return time.perf_counter() - t0


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    steps = int(seconds * 1000)
    core(1000), baseline(1000)  # warm up
    t_core, t_base = core(steps), baseline(steps)
    print(f'rig model, {steps} steps of 1 ms (launch gear, RK4, {HANDLE_NM:g} N·m on the handle):')
    print(f'  core RigModel.step : {steps / t_core:12,.0f} steps/s  '
          f'({t_core / steps * 1e6:6.2f} us/step, {steps / t_core / 1000:7.1f}x real time)')
    print(f'  bare Euler baseline: {steps / t_base:12,.0f} steps/s  '
          f'({t_base / steps * 1e6:6.2f} us/step)')
    print(f'  core / baseline time per step: {t_core / t_base:.1f}x')


if __name__ == '__main__':
    main()
