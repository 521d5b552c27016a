"""Decode a scenario run's bag into the pure-core Recording the checks read (rclpy's CDR)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, UInt8

from rbla_ros import graph
from rbla_ros.bag.format import read_bag, ReadResult
from rbla_ros.errors import BagError, FrameError
from rbla_ros.nodes.common import diagnostic_level, stamp_ns
from rbla_ros.scenario.recording import DiagnosticRecord, FaultWindow, Recording, Series

#: The topics a scenario run records (absolute names).
TOPICS = tuple('/' + t for t in (graph.JOINT_STATES, graph.TRUTH, graph.FAULTS, graph.GEAR,
                                 graph.ENGAGED, graph.STEP_ACK, graph.DEMAND, graph.MODE)) + (
    graph.DIAGNOSTICS,)


def _series(samples: list[tuple[int, Any]], t0_ns: int) -> Series:
    if not samples:
        return Series()
    names = list(samples[0][1].name)
    index = {n: names.index(n) for n in names}
    rows = []
    for stamp, msg in samples:
        if list(msg.name) != names:
            continue
        pos, vel, eff = msg.position, msg.velocity, msg.effort
        a, s = index[graph.AXLE], index[graph.SPRING]
        h = index.get(graph.HANDLE)
        d = index.get(graph.DERAILLEUR)
        rows.append(((stamp - t0_ns) * 1e-9, pos[a], vel[a], eff[a], pos[s], eff[s],
                     eff[h] if h is not None else 0.0, pos[d] if d is not None else np.nan))
    cols = np.array(rows, dtype=float).T if rows else np.zeros((8, 0))
    return Series(t=cols[0], axle_angle=cols[1], axle_speed=cols[2], axle_torque=cols[3],
                  spring_angle=cols[4], spring_torque=cols[5], handle_torque=cols[6],
                  engaged=cols[7])


def read_recording(bag: Path, *, lockstep: bool) -> Recording:
    """The run's Recording; see :mod:`rbla_ros.scenario.recording` for the time axis.

    Raises:
        BagError: if the bag cannot be read, or has no rbla/truth (the plant had no faults file).

    """
    result = ReadResult()
    truth: list[tuple[int, Any]] = []
    measured: list[tuple[int, Any]] = []
    truth_log: list[tuple[int, int]] = []
    acks: list[tuple[int, int]] = []
    gears: list[tuple[int, int]] = []
    faults_msg: Any = None
    edges: dict[str, list[int]] = {}  # label -> [start stamp, end stamp] on the plant's clock
    levels: dict[str, int] = {}
    diags: list[tuple[int, int, Any]] = []
    for m in read_bag(bag, result):
        if m.topic == '/' + graph.TRUTH:
            msg = deserialize_message(m.data, JointState)
            truth.append((stamp_ns(msg.header), msg))
            truth_log.append((m.log_time_ns, stamp_ns(msg.header)))
        elif m.topic == '/' + graph.JOINT_STATES:
            msg = deserialize_message(m.data, JointState)
            measured.append((stamp_ns(msg.header), msg))
        elif m.topic == '/' + graph.STEP_ACK:
            ack = deserialize_message(m.data, Header)
            try:
                gear = graph.decode_ack(ack.frame_id)
            except FrameError:
                continue
            if gear is not None:
                acks.append((stamp_ns(ack), gear))
        elif m.topic == '/' + graph.GEAR:
            gears.append((m.log_time_ns, int(deserialize_message(m.data, UInt8).data)))
        elif m.topic == '/' + graph.FAULTS:
            faults_msg = deserialize_message(m.data, DiagnosticArray)
            for st in faults_msg.status:
                level = diagnostic_level(st.level)
                if level != levels.get(st.name, 0):
                    edges.setdefault(st.name, []).append(stamp_ns(faults_msg.header))
                levels[st.name] = level
        elif m.topic == graph.DIAGNOSTICS:
            msg = deserialize_message(m.data, DiagnosticArray)
            diags.append((m.log_time_ns, stamp_ns(msg.header), msg))
    if result.error is not None:
        raise result.error
    if not truth:
        raise BagError(f'{bag}: no {graph.TRUTH} samples (was the plant given a fault_file?)')
    truth.sort(key=lambda x: x[0])
    t0 = 0 if lockstep else truth[0][0]
    rec = Recording(truth=_series(truth, t0), measured=_series(sorted(
        measured, key=lambda x: x[0]), t0), t0_ns=t0)
    if lockstep:
        rec.commands = [((s - t0) * 1e-9, g) for s, g in sorted(acks)]
    else:
        rec.commands = [((t - t0) * 1e-9, g) for t, g in gears]
    # Diagnostics: on wall time their stamps are on the plant's clock; in lock-step the model
    # time at which each was logged, from the truth samples' own log times.
    log_t = np.array([lt for lt, _ in truth_log], dtype=float)
    model_t = np.array([st for _, st in truth_log], dtype=float)
    order = np.argsort(log_t)
    for log_ns, header_ns, msg in diags:
        t_s = (float(np.interp(log_ns, log_t[order], model_t[order])) * 1e-9 if lockstep
               else (header_ns - t0) * 1e-9)
        for st in msg.status:
            rec.diagnostics.append(DiagnosticRecord(
                t_s, st.name, diagnostic_level(st.level), st.message,
                {kv.key: kv.value for kv in st.values}))
    if faults_msg is not None:
        for st in faults_msg.status:
            v = {kv.key: kv.value for kv in st.values}
            start, end = float(v.get('start_s', 'nan')), float(v.get('end_s', 'inf'))
            seen = edges.get(st.name, [])
            if not lockstep and seen:
                # On wall time the stamps follow the wall clock, skipped steps included: the
                # fault's edges as stamped are where it sits on the recording's time axis.
                start = (seen[0] - t0) * 1e-9
                end = (seen[1] - t0) * 1e-9 if len(seen) > 1 else end
            rec.faults.append(FaultWindow(st.name, v.get('kind', ''), v.get('class', ''),
                                          start, end, int(v.get('affected', '0'))))
    return rec

