"""Drive cycles: the packaged EPA traces, their kinematics, and the cycle energy of Eq. (19)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
import io
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rbla_ros.errors import ConfigError

FloatArray = npt.NDArray[np.float64]

#: Metres per second in one mile per hour (exact: 1609.344 m / 3600 s).
MPH = 0.44704
#: The packaged UDDS trace (provenance in the file's header and docs/paper-notes.md).
UDDS_PATH = Path(__file__).resolve().parents[1] / 'data' / 'udds.csv'
#: The packaged HWFET trace, from the same FASTSim 3.1.0 resources (provenance in its header).
HWFET_PATH = UDDS_PATH.with_name('hwfet.csv')
#: The packaged cycles by name: the city (UDDS, the paper's) and the highway (HWFET).
CYCLES = {'udds': UDDS_PATH, 'hwfet': HWFET_PATH}


def cycle_label(spec: str | Path | None) -> str:
    """A short name for a cycle argument: 'udds', 'hwfet', or the file's stem."""
    if spec in (None, ''):
        return 'udds'
    text = str(spec)
    return text.lower() if text.lower() in CYCLES else Path(text).stem


@dataclass(frozen=True)
class DriveCycle:
    """A speed trace sampled at increasing times; between samples the speed is linear.

    Attributes:
        t_s: sample times [s].
        v_m_s: speeds [m/s].

    """

    t_s: FloatArray
    v_m_s: FloatArray

    def __post_init__(self) -> None:
        """Check the trace.

        Raises:
            ConfigError: if times do not increase, speeds are negative or non-finite.

        """
        if self.t_s.shape != self.v_m_s.shape or self.t_s.size < 2:
            raise ConfigError('cycle_file', 'needs at least two (time, speed) samples')
        if not np.all(np.isfinite(self.t_s)) or not np.all(np.isfinite(self.v_m_s)):
            raise ConfigError('cycle_file', 'holds a non-finite time or speed')
        if np.any(np.diff(self.t_s) <= 0.0):
            raise ConfigError('cycle_file', 'times must strictly increase')
        if np.any(self.v_m_s < 0.0):
            raise ConfigError('cycle_file', 'speeds must be >= 0')

    @property
    def duration_s(self) -> float:
        """Last sample time minus the first [s]."""
        return float(self.t_s[-1] - self.t_s[0])

    def segment(self, t: float) -> int:
        """Index i of the segment [t_i, t_i+1) holding ``t`` (clamped to the trace)."""
        i = int(np.searchsorted(self.t_s, t, side='right')) - 1
        return min(max(i, 0), self.t_s.size - 2)

    def acceleration(self, i: int) -> float:
        """Eq. (20) on segment i: (v_i+1 - v_i) / (t_i+1 - t_i) [m/s^2]."""
        return float((self.v_m_s[i + 1] - self.v_m_s[i]) / (self.t_s[i + 1] - self.t_s[i]))

    def speed(self, t: float) -> float:
        """Linearly interpolated speed [m/s]; the end speed after the trace."""
        if t >= self.t_s[-1]:
            return float(self.v_m_s[-1])
        i = self.segment(t)
        return float(self.v_m_s[i] + self.acceleration(i) * (t - self.t_s[i]))

    def positive_kinetic_energy(self, mass_kg: float) -> float:
        """Eq. (19): 1/2 m sum over rising steps of (v_i^2 - v_i-1^2) [J]."""
        v = self.v_m_s
        rises = v[1:] > v[:-1]
        return float(0.5 * mass_kg * np.sum(v[1:][rises] ** 2 - v[:-1][rises] ** 2))

    def distance_m(self) -> float:
        """Eq. (21) summed: the trapezoid distance of the trace [m]."""
        return float(np.sum(0.5 * (self.v_m_s[1:] + self.v_m_s[:-1]) * np.diff(self.t_s)))


def load_cycle(path: str | Path | None = None) -> DriveCycle:
    """Read a ``time_s,speed_mph`` (or ``time_s,speed_m_s``) CSV; '#' lines are comments.

    Args:
        path: the file, or the name of a packaged cycle ('udds', 'hwfet'); None or '' for
            the UDDS.

    Raises:
        ConfigError: naming ``cycle_file`` if the file is missing or malformed.

    """
    named = str(path).lower() if path not in (None, '') else 'udds'
    where = CYCLES[named] if named in CYCLES else Path(str(path))
    try:
        text = where.read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError('cycle_file', f'cannot read {where}: {err}') from err
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith('#')]
    reader = csv.DictReader(io.StringIO('\n'.join(rows)))
    fields = reader.fieldnames or []
    if 'time_s' not in fields or not ({'speed_mph', 'speed_m_s'} & set(fields)):
        raise ConfigError('cycle_file', f'{where} needs columns time_s and speed_mph or '
                          f'speed_m_s, has {fields}')
    scale, column = (MPH, 'speed_mph') if 'speed_mph' in fields else (1.0, 'speed_m_s')
    t, v = [], []
    for n, row in enumerate(reader, start=2):
        try:
            t.append(float(row['time_s']))
            v.append(float(row[column]) * scale)
        except (TypeError, ValueError) as err:
            raise ConfigError('cycle_file', f'{where} data row {n}: {err}') from err
    if any(math.isnan(x) for x in v):
        raise ConfigError('cycle_file', f'{where} holds NaN speeds')
    return DriveCycle(np.asarray(t, dtype=np.float64), np.asarray(v, dtype=np.float64))
