"""The stray-publisher trial of issue 22: a second publisher on derailleur/gear during rig_demo.

Runs ``rig_demo --springs 0.72`` and, in this process, a plain rclpy node named
``stray_publisher``.  Once the controller holds a full spring in idle (rbla/mode idle, the
spring angle at or above --full-rad, the chain on the idle gear), the node makes a publisher
on derailleur/gear, latched as the controller's, and 0.3 s later publishes ``UInt8(0)`` (the
brake gear) on it at 20 Hz for 1.5 s.  It prints what
the rig did (the gear it engaged, its largest spring angle during and after) and every
non-OK /diagnostics message of the plant and the controller, then rig_demo's verdict.

    python3 bench/stray_trial.py [--full-rad 4.4] [--rate-hz 20] [--seconds 1.5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time

from common import ROOT  # noqa: F401 (puts the checkout first on sys.path)
from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8

#: config/rig.yaml's idle gear: the trial starts once the chain is on it.
IDLE_GEAR = 1
#: From the stray's publisher to its first command [s] (as rbla_ros.apps.stray_commander).
ANNOUNCE_S = 0.3
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def main() -> int:
    """Run the trial; 0 whatever rig_demo's verdict (it is printed)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--full-rad', type=float, default=4.4)
    ap.add_argument('--rate-hz', type=float, default=20.0)
    ap.add_argument('--seconds', type=float, default=1.5)
    args = ap.parse_args()
    out = tempfile.mkdtemp(prefix='stray_trial_')
    demo = subprocess.Popen([sys.executable, '-m', 'rbla_ros.apps.rig_demo', '--springs',
                             '0.72', '--out', out, '--no-bag'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node('stray_publisher')
    state = {'mode': '', 'angle': 0.0}
    seen: list[tuple[float, str]] = []
    engaged: list[tuple[float, int]] = []
    angles: list[tuple[float, float]] = []

    def on_js(msg: JointState) -> None:
        names = list(msg.name)
        now = time.monotonic()
        state['angle'] = msg.position[names.index('spring')]
        angles.append((now, state['angle']))
        gear = msg.position[names.index('derailleur')]  # the engaged gear (NaN: not known)
        if gear == gear:
            engaged.append((now, int(gear)))

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if ('plant' in st.name or 'mode_controller' in st.name) and st.level[0] > 0:
                seen.append((time.monotonic(), f'{st.name}: level {st.level[0]}: {st.message}'))

    node.create_subscription(JointState, 'joint_states', on_js, 100)
    node.create_subscription(String, 'rbla/mode',
                             lambda m: state.__setitem__('mode', m.data), LATCHED)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    pub = None  # made when the trial starts: a publisher there from the start would keep
    # the rig from taking the controller's first command at all (docs/security.md)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    start = end = 0.0
    while demo.poll() is None:
        ex.spin_once(timeout_sec=0.01)
        now = time.monotonic()
        if (not start and state['mode'].startswith('idle') and state['angle'] >= args.full_rad
                and engaged and engaged[-1][1] == IDLE_GEAR):
            pub = node.create_publisher(UInt8, 'derailleur/gear', LATCHED)
            start, end = now, now + ANNOUNCE_S + args.seconds
            print(f'stray: publishing UInt8(0) at {args.rate_hz:g} Hz for {args.seconds:g} s '
                  f'(mode {state["mode"]!r}, spring {state["angle"]:.3f} rad)', flush=True)
            next_pub = now + ANNOUNCE_S
        if pub is not None and now < end and now >= next_pub:
            pub.publish(UInt8(data=0))
            next_pub += 1.0 / args.rate_hz
    text = demo.stdout.read() if demo.stdout else ''
    if not start:
        print('stray: the spring never reached --full-rad in idle')
    else:
        pairs = zip(engaged[1:], engaged[:-1], strict=True)
        during = [(round(t - start, 2), g) for (t, g), (_, prev) in pairs
                  if start <= t <= end + 0.5 and g != prev]
        during = [(0.0, next(g for t, g in reversed(engaged) if t <= start))] + during
        worst = max((a for t, a in angles if t >= start), default=float('nan'))
        print("rig: gears engaged (s from the stray's publisher, gear) to 0.5 s after its last "
              f'command ({end - start:.1f} s): {during}; '
              f'largest spring angle from then on {worst:.3f} rad')
        print('/diagnostics (plant, controller), not OK, from the stray on:')
        for message in dict.fromkeys(m for t, m in seen if t >= start):
            print('  ' + message[:300])
    print('rig_demo:', ' | '.join(text.strip().splitlines()[-4:]))
    print(f'rig_demo exit status {demo.returncode}')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
