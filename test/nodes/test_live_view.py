"""The live view against a client nobody here wrote: Foxglove's own, in Node.

test/live_client/client.js uses only @foxglove/ws-protocol, @foxglove/rosmsg and
@foxglove/rosmsg2-serialization from the npm registry (pinned in its package.json and
package-lock.json; the ``live_client`` fixture installs them with ``npm ci``).  It connects to
``rig_demo --live``, subscribes to joint_states and /diagnostics, decodes them, and the test
checks what it decoded against the bag the same run recorded, read by rosbags.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import socket
import subprocess
import sys
import time
from typing import Any

from conftest import ROOT, spin_until
import pytest

CLIENT = ROOT / 'test' / 'live_client'
#: The rig's sensor period (config/rig.yaml publish_rate_hz 200) [ns].
PERIOD_NS = 5_000_000
WINDOW_S = 5


@pytest.fixture(scope='module')
def live_client() -> Path:
    """The Node client with its packages: ``npm ci`` from the lock file if they are missing.

    No Node.js, or an install that fails, fails the test with the reason; it never skips.
    """
    node, npm = shutil.which('node'), shutil.which('npm')
    if node is None or npm is None:
        pytest.fail('the live view test needs Node.js and npm (Debian: apt-get install nodejs '
                    'npm); .ci/run installs the client with npm ci in test/live_client')
    if not (CLIENT / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir():
        done = subprocess.run([npm, 'ci', '--no-audit', '--no-fund'], cwd=CLIENT,
                              capture_output=True, text=True, timeout=300)
        if done.returncode != 0:
            pytest.fail(f'npm ci in {CLIENT} failed ({done.returncode}): '
                        f'{done.stdout[-2000:]}{done.stderr[-2000:]}')
    return CLIENT


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def bag_messages(bag: Path) -> dict[str, list[Any]]:
    """The recording, read by rosbags (independent of this project's reader)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    out: dict[str, list[Any]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def test_foxglove_client_decodes_the_recorded_run(live_client: Path, ros: tuple[Any, Any],
                                                  tmp_path: Path) -> None:
    """rig_demo --live and Foxglove's client: joint_states at 200 Hz for 5 s, stamps in order
    and none missing, every value equal to the bag's message of the same stamp; /diagnostics
    decoded as recorded; the view subscribes joint_states only while the client watches it."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    context, executor = ros
    port = free_port()
    out = tmp_path / 'demo'
    demo = subprocess.Popen(
        [sys.executable, '-m', 'rbla_ros.apps.rig_demo', '--springs', '0.36', '--live',
         '--live-port', str(port), '--out', str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    client = subprocess.Popen(
        ['node', 'client.js', '--url', f'ws://127.0.0.1:{port}',
         '--topics', '/joint_states,/diagnostics', '--seconds', str(WINDOW_S),
         '--out', str(tmp_path / 'decoded.json'), '--connect-timeout', '60'],
        cwd=live_client, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Node('live_probe', context=context)
    executor.add_node(probe)
    subscribed: list[tuple[float, str]] = []  # the view's own word: what it subscribes now
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: subscribed.extend(
        (time.monotonic(), {v.key: v.value for v in s.values}.get('subscribed', ''))
        for s in m.status if s.name.endswith('/live_view')), 50)
    try:
        assert spin_until(executor, lambda: client.poll() is not None, 120.0), 'client hung'
        client_out = client.stdout.read() if client.stdout else ''
        left = time.monotonic()
        assert client.returncode == 0, client_out
        assert spin_until(executor, lambda: any(
            at > left + 0.5 and what == 'none' for at, what in subscribed), 10.0), subscribed
        assert any('/joint_states' in what for _, what in subscribed), subscribed
        assert spin_until(executor, lambda: demo.poll() is not None, 120.0), 'demo hung'
        demo_out = demo.stdout.read() if demo.stdout else ''
        assert demo.returncode == 0, demo_out
    finally:
        for proc in (client, demo):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    print(client_out)
    assert 'subprotocol foxglove.sdk.v1' in client_out
    got = json.loads((tmp_path / 'decoded.json').read_text(encoding='utf-8'))['got']
    states, diagnostics = got['/joint_states'], got['/diagnostics']

    stamps = [int(m['stamp_ns']) for m in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False)), 'stamps out of order'
    # 200 Hz over the 5 s window: the span of the stamps, one sample per 5 ms.
    assert len(stamps) >= 0.98 * WINDOW_S * 1e9 / PERIOD_NS, len(stamps)
    bags = list((out / 'bags').glob('rig_k0p36*'))
    assert len(bags) == 1, bags
    recorded = bag_messages(bags[0])
    by_stamp = {stamp(m): m for m in recorded['/joint_states']}
    # None missing: every sample the recording has inside the client's window, the client has.
    window = [s for s in by_stamp if stamps[0] <= s <= stamps[-1]]
    assert sorted(window) == stamps, (len(window), len(stamps))
    for m in states:
        r = by_stamp[int(m['stamp_ns'])]
        assert m['name'] == list(r.name)
        assert m['position'] == r.position.tolist()
        assert m['velocity'] == r.velocity.tolist()
        assert m['effort'] == r.effort.tolist()

    # /diagnostics: each decoded array is one the bag recorded (same stamp, same statuses).
    assert len(diagnostics) >= 3
    recorded_diag = {(stamp(m), m.status[0].name): m for m in recorded['/diagnostics']}
    matched = 0
    for d in diagnostics:
        r = recorded_diag.get((int(d['stamp_ns']), d['status'][0]['name']))
        if r is None:
            continue  # the logger's own, or one published before it recorded
        matched += 1
        for got_status, rec_status in zip(d['status'], r.status, strict=True):
            assert got_status['message'] == rec_status.message
            assert got_status['values'] == {v.key: v.value for v in rec_status.values}
    assert matched >= 3, (matched, len(diagnostics))


def test_live_view_refuses_a_remote_address(tmp_path: Path) -> None:
    """host 0.0.0.0 without allow_remote: refused at start with the reason, exit status 2."""
    from rbla_ros.apps.processes import node_command

    done = subprocess.run(node_command('live_view', overrides={'host': '0.0.0.0'},
                                       scratch_dir=tmp_path),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert 'invalid parameter host: 0.0.0.0 is not a loopback address' in done.stderr
