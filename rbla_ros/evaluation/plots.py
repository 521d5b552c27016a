"""PNG plots (matplotlib, headless Agg backend), kept out of the numeric core."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from rbla_ros.evaluation.analysis import RigRecording, TorqueLine  # noqa: E402
from rbla_ros.evaluation.epa import CycleResult  # noqa: E402
from rbla_ros.model.cycle import DriveCycle  # noqa: E402
from rbla_ros.model.design import LaunchResponse  # noqa: E402


def _save(fig: Any, path: Path) -> Path:
    """Lay ``fig`` out, write it to ``path`` (making its folder) and close it."""
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def fig10(lines: Sequence[tuple[str, TorqueLine, float, float]], path: Path, *,
          transport: str = 'DDS') -> Path:
    """Axle torque against axle angle in the brake gear, one curve per spring, as in Fig. 10.

    Args:
        lines: (label, measured line, predicted slope [N·m/rad], drag [N·m]) per spring.
        path: the PNG to write.
        transport: what joined the emulated rig to the controller, for the legend.

    """
    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=120)
    for label, line, slope, drag in lines:
        every = max(1, len(line.angle_rad) // 40)
        shown = ax.plot(line.angle_rad[::every], line.torque_nm[::every], 'o', ms=3.5,
                        label=f'{label} (emulated over {transport})')
        ax.plot(line.angle_rad, drag + slope * line.angle_rad, ls='-', lw=1.0,
                color=shown[0].get_color(), label=f'{label}: {drag:g} + {slope:.4f}·θ (Eq. 5)')
    ax.set_xlabel('axle angle since brake engaged θ_w [rad]')
    ax.set_ylabel('handle torque [N·m]')
    ax.set_title('RB mode braking torque on the benchtop rig (cf. paper Fig. 10)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def fig7(rec: RigRecording, wheel_radius_m: float, path: Path) -> Path:
    """Speed, spring angle and mode over the drive cycle, as in the paper's Fig. 7."""
    return _activity(rec.t_s, rec.axle_speed * wheel_radius_m * 3.6, rec.spring_angle,
                     rec.modes(), 'RBLA activity over the EPA city cycle (cf. paper Fig. 7)',
                     path)


def fig7_cycle(cycle: DriveCycle, result: CycleResult, path: Path) -> Path:
    """Fig. 7 from ``rbla_design cycle``: the trace, the spring angle and the mode per step."""
    code = {'brake': 1, 'idle': 0, 'launch': -1}
    return _activity(cycle.t_s, cycle.v_m_s * 3.6, result.theta,
                     [code[m] for m in result.mode],
                     'RBLA activity over the EPA city cycle, §5 evaluation (cf. paper Fig. 7)',
                     path)


def fig4(lr: LaunchResponse, path: Path) -> Path:
    """Position, velocity and acceleration of the launch (8)-(15), as in the paper's Fig. 4."""
    import numpy as np

    t = np.linspace(0.0, lr.time_to_top_speed, 200)
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.5), dpi=110, sharex=True)
    for ax, f, label in ((axes[0], lr.position, 'position [m]'),
                         (axes[1], lr.velocity, 'velocity [m/s]'),
                         (axes[2], lr.acceleration, 'acceleration [m/s²]')):
        ax.plot(t, [f(x) for x in t], lw=1.2)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[2].set_xlabel('time [s]')
    axes[0].set_title('Launch assist response, Eqs. (8)-(15) (cf. paper Fig. 4)')
    return _save(fig, path)


def spring_curve(k_theta: float, theta_max: float, stress_pa: float, limit_pa: float,
                 title: str, path: Path) -> Path:
    """Spring torque and bending stress against deflection up to theta_smax, with the limit."""
    import numpy as np

    theta = np.linspace(0.0, theta_max, 100)
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    ax.plot(theta, k_theta * theta, lw=1.2, label='torque k_θ θ (16)')
    ax.set_xlabel('deflection θ [rad]')
    ax.set_ylabel('torque [N·m]')
    other = ax.twinx()
    other.plot(theta, stress_pa / 1e6 * theta / theta_max, color='tab:red', lw=1.2,
               label='bending stress (17)')
    other.axhline(limit_pa / 1e6, color='tab:red', ls='--', lw=0.8, label='stress limit')
    other.set_ylabel('stress [MPa]')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.legend(loc='upper left', fontsize=8)
    return _save(fig, path)


def economy_bars(bars: Sequence[tuple[str, float]], eta0: float, path: Path) -> Path:
    """Fuel economies side by side (the report's: the paper's and this project's measures)."""
    fig, ax = plt.subplots(figsize=(8.0, 4.0), dpi=110)
    labels = [b[0] for b in bars]
    ax.barh(labels, [b[1] for b in bars], color='tab:blue')
    ax.axvline(eta0, color='k', ls='--', lw=0.8, label=f'no RBLA, {eta0:g} mpg')
    for i, (_, value) in enumerate(bars):
        ax.text(value, i, f' {value:.2f}', va='center', fontsize=8)
    values = [b[1] for b in bars]
    ax.set_xlim(min(values + [eta0]) * 0.95, max(values) * 1.04)
    ax.set_xlabel('fuel economy [mpg]')
    ax.set_title('Table 1 sedan on the UDDS: the paper against this evaluation')
    ax.legend(fontsize=8)
    return _save(fig, path)


def convergence(best: Sequence[float], reference: float, path: Path) -> Path:
    """Best eta_obj per generation of the optimization, with Table 1's design as a line."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    ax.plot(range(1, len(best) + 1), best, lw=1.2, label='best so far')
    ax.axhline(reference, color='tab:red', ls='--', lw=1.0, label='Table 1 design')
    ax.set_xlabel('generation')
    ax.set_ylabel('η_obj, Eq. (31) [mpg]')
    ax.set_title('Design optimization convergence (differential evolution)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)


def _activity(t: Any, speed_kmh: Any, theta: Any, modes: Any, title: str, path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 6.5), dpi=110, sharex=True,
                             gridspec_kw={'height_ratios': [2, 2, 1]})
    axes[0].plot(t, speed_kmh, lw=0.8)
    axes[0].set_ylabel('speed [km/h]')
    axes[1].plot(t, theta, lw=0.8, color='tab:green')
    axes[1].set_ylabel('spring angle θ_s [rad]')
    axes[2].step(t, modes, where='post', lw=0.8, color='tab:red')
    axes[2].set_yticks([-1, 0, 1], ['launch', 'idle', 'brake'])
    axes[2].set_xlabel('cycle time [s]')
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def pareto_front(rows: Sequence[dict[str, Any]], front: Sequence[dict[str, Any]],
                 path: Path) -> Path:
    """Fuel-economy gain against added mass: every sweep point, and the Pareto front.

    Points are marked by cycle (colour) and material (shape); infeasible ones are hollow.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=110)
    cycles = sorted({r['cycle'] for r in rows})
    materials = sorted({r['material'] for r in rows})
    shapes = dict(zip(materials, 'osD^v<>', strict=False))
    colours = dict(zip(cycles, plt.rcParams['axes.prop_cycle'].by_key()['color'], strict=False))
    for r in rows:
        colour = colours[r['cycle']]
        ax.scatter(r['added_mass_kg'], r['gain_pct'], marker=shapes[r['material']], s=36,
                   facecolors=colour if r['feasible'] else 'none', edgecolors=colour)
    if front:
        ax.plot([r['added_mass_kg'] for r in front], [r['gain_pct'] for r in front],
                color='black', lw=1.0, ls='--', label='Pareto front (feasible)')
    for c in cycles:
        ax.scatter([], [], color=colours[c], marker='o', label=c)
    for m in materials:
        ax.scatter([], [], color='grey', marker=shapes[m], label=m)
    ax.set_xlabel('added mass m_d [kg]')
    ax.set_ylabel('fuel-economy gain before the mass penalty [%]')
    ax.set_title('Design sweep: gain against added mass (hollow: a constraint broken)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
