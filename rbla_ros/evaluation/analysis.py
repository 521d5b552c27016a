"""Energy accounting and the Fig. 10 torque-angle line, from recorded rig joint states.

Each recorded sample carries the axle angle, axle speed, spring angle, spring speed and the
handle (operator) torque.  The mode in force at a sample follows from the two speeds alone:
the spring speed is ``spring_rate * axle_speed``, positive in the brake gear, negative in the
launch gear and zero in idle.  So no other topic has to be aligned in time with joint_states.

Energies use end-point states wherever the physics allows (spring energy, kinetic energy, drag
work = drag torque x axle angle), so a dropped sample changes nothing.  Operator work is the
one integral: the trapezoid sum of handle torque over axle angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rbla_ros.model.rig import RigConfig

FloatArray = npt.NDArray[np.float64]

#: |spring speed / axle speed| below this counts as idle [rad/rad].
IDLE_RATE = 1e-6
#: Axle speeds below this give no mode information [rad/s].
MIN_SPEED = 1e-3


@dataclass(frozen=True)
class RigRecording:
    """Joint-state samples of one run, in arrival order (all arrays of one length).

    Attributes:
        t_s: sample stamps [s].
        axle_angle: [rad].  axle_speed: [rad/s].
        spring_angle: [rad].  spring_speed: [rad/s].
        handle_torque: operator torque [N·m].
        axle_torque: torque of the RBLA, drag included, on the axle [N·m].

    """

    t_s: FloatArray
    axle_angle: FloatArray
    axle_speed: FloatArray
    spring_angle: FloatArray
    spring_speed: FloatArray
    handle_torque: FloatArray
    axle_torque: FloatArray

    def modes(self) -> npt.NDArray[np.int8]:
        """+1 brake, -1 launch, 0 idle or unknown, per sample."""
        moving = np.abs(self.axle_speed) > MIN_SPEED
        rate = np.where(moving, self.spring_speed / np.where(moving, self.axle_speed, 1.0), 0.0)
        out = np.zeros(rate.shape, dtype=np.int8)
        out[rate > IDLE_RATE] = 1
        out[rate < -IDLE_RATE] = -1
        return out


@dataclass(frozen=True)
class Window:
    """A contiguous run of samples [first, last] (inclusive indices)."""

    first: int
    last: int


@dataclass(frozen=True)
class RigSummary:
    """The demo's figures.

    Attributes:
        operator_work_brake_j: handle work while the brake gear was engaged [J].
        stored_j: spring energy at its peak, 1/2 k x^2 [J].
        peak_spring_angle_rad: [rad].
        released_j: spring energy released while the launch gear was engaged [J].
        kinetic_gain_j: axle kinetic-energy gain over the same window [J].
        drag_work_launch_j: drag work over the same window [J].
        balance_error: (released - kinetic_gain - drag) / released [-].
        round_trip: kinetic_gain / operator_work_brake: how much of the braking work came back
            as axle motion, drag included [-].
        spring_efficiency: released / stored [-].

    """

    operator_work_brake_j: float
    stored_j: float
    peak_spring_angle_rad: float
    released_j: float
    kinetic_gain_j: float
    drag_work_launch_j: float
    balance_error: float
    round_trip: float
    spring_efficiency: float


def windows(modes: npt.NDArray[np.int8], value: int) -> list[Window]:
    """Contiguous runs of ``modes == value``."""
    hits = np.flatnonzero(modes == value)
    if hits.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(hits) > 1)
    starts = np.concatenate(([hits[0]], hits[breaks + 1]))
    ends = np.concatenate((hits[breaks], [hits[-1]]))
    return [Window(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def span(found: list[Window], what: str) -> Window:
    """From the first window's start to the last window's end.

    A brief safety idle inside a brake or launch sequence therefore stays inside its window:
    the energy balances hold across it, because the axle inertia is the same in every gear.

    Raises:
        ValueError: if there is no window.

    """
    if not found:
        raise ValueError(f'the recording has no {what}-gear sample')
    return Window(found[0].first, found[-1].last)


def summarize(rec: RigRecording, config: RigConfig) -> RigSummary:
    """Energy figures of one brake-hold-launch run.

    The brake window runs from the first to the last brake-gear sample, and the launch window
    from the sample before the first launch-gear sample (the last state before the launch
    ratio acts) to the last launch-gear sample.

    Raises:
        ValueError: if the recording has no brake or no launch window.

    """
    spring = config.spring
    modes = rec.modes()
    brake = span(windows(modes, 1), 'brake')
    launch = span(windows(modes, -1), 'launch')
    a = max(brake.first - 1, 0)
    b = brake.last + 1 if brake.last + 1 < len(modes) else brake.last
    d_theta = np.diff(rec.axle_angle[a:b + 1])
    torque_mid = 0.5 * (rec.handle_torque[a:b] + rec.handle_torque[a + 1:b + 1])
    work_in = float(np.sum(torque_mid * d_theta))
    peak = float(np.max(rec.spring_angle))
    stored = spring.energy(peak)
    i, j = max(launch.first - 1, 0), launch.last
    released = (spring.energy(float(rec.spring_angle[i]))
                - spring.energy(float(rec.spring_angle[j])))
    inertia = config.inertia_kg_m2
    gain = 0.5 * inertia * (float(rec.axle_speed[j]) ** 2 - float(rec.axle_speed[i]) ** 2)
    drag = config.drag_torque_nm * abs(float(rec.axle_angle[j] - rec.axle_angle[i]))
    return RigSummary(
        operator_work_brake_j=work_in, stored_j=stored, peak_spring_angle_rad=peak,
        released_j=released, kinetic_gain_j=gain, drag_work_launch_j=drag,
        balance_error=(released - gain - drag) / released if released else float('nan'),
        round_trip=gain / work_in if work_in else float('nan'),
        spring_efficiency=released / stored if stored else float('nan'))


@dataclass(frozen=True)
class TorqueLine:
    """Least-squares line of handle torque against axle angle in the brake gear (Fig. 10)."""

    slope_nm_per_rad: float
    offset_nm: float
    angle_rad: FloatArray
    torque_nm: FloatArray


def brake_torque_line(rec: RigRecording, *, min_speed_fraction: float = 0.99) -> TorqueLine:
    """Fit torque = offset + slope * angle over the steady part of the brake window.

    Angles are measured from the first brake-gear sample.  Only samples at (nearly) the
    window's top speed and in the brake gear are used, so that neither the operator's
    acceleration nor a brief idle enters.

    Raises:
        ValueError: if the recording has no brake window.

    """
    modes = rec.modes()
    win = span(windows(modes, 1), 'brake')
    sl = slice(win.first, win.last + 1)
    speed = rec.axle_speed[sl]
    steady = (speed >= min_speed_fraction * float(np.max(speed))) & (modes[sl] == 1)
    angle = rec.axle_angle[sl] - rec.axle_angle[win.first]
    torque = rec.handle_torque[sl]
    slope, offset = np.polyfit(angle[steady], torque[steady], 1)
    return TorqueLine(float(slope), float(offset), angle, torque)
