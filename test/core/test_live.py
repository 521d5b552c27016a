"""The live view's core (rbla_ros.live) and its Foxglove layout, without ROS."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.live.watchers import check_bind, OutboxDrops, Watchers
from rbla_ros.params.specs import LIVE_VIEW_PARAMS

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize('host', ['127.0.0.1', '127.0.0.2', '::1', 'localhost'])
def test_loopback_hosts_are_allowed(host: str) -> None:
    check_bind(host, allow_remote=False)


@pytest.mark.parametrize('host', ['0.0.0.0', '192.168.1.20', '::'])
def test_other_hosts_need_allow_remote(host: str) -> None:
    with pytest.raises(ConfigError, match='host: .* is not a loopback address'):
        check_bind(host, allow_remote=False)
    check_bind(host, allow_remote=True)


def test_a_host_that_is_no_address_is_named() -> None:
    with pytest.raises(ConfigError, match="host: 'rig-pc' is not an IP address"):
        check_bind('rig-pc', allow_remote=False)


def test_a_topic_is_wanted_from_its_first_watcher_to_its_last() -> None:
    w = Watchers()
    assert w.watch(1, '/joint_states') is True      # first: subscribe
    assert w.watch(2, '/joint_states') is False     # already subscribed
    assert w.watch(2, '/diagnostics') is True
    assert w.topics() == {'/joint_states', '/diagnostics'} and w.clients == 2
    assert w.unwatch(1, '/joint_states') is False   # client 2 still watches it
    assert w.clients == 1
    assert w.unwatch(2, '/joint_states') is True    # the last one: drop it
    assert w.topics() == {'/diagnostics'} and w.count('/joint_states') == 0
    assert w.unwatch(2, '/diagnostics') is True and w.clients == 0 and not w.topics()


def test_outbox_reports_are_counted_per_client() -> None:
    """The lines foxglove-sdk 0.30.3 logs (logger ...connected_client.send_lossy): the first
    drop of an episode, as seen from a client that stopped reading, then the counted ones."""
    drops = OutboxDrops()
    assert drops.parse('outbox for client 127.0.0.1:45566 full')
    assert drops.parse('outbox for client 127.0.0.1:45566 full (41 dropped since last warning)')
    assert drops.parse('outbox for client 127.0.0.1:50000 full')
    assert not drops.parse('Registered client 127.0.0.1:45566')
    assert drops.by_client == {'127.0.0.1:45566': 42, '127.0.0.1:50000': 1}
    assert drops.total == 43
    assert drops.describe() == '127.0.0.1:45566 42, 127.0.0.1:50000 1'


def _leaves(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _leaves(node['first']) + _leaves(node['second'])


def test_the_layout_shows_what_a_bench_engineer_watches() -> None:
    """config/foxglove/rig_layout.json: every panel of the mosaic is configured; it plots the
    gears commanded and engaged, the spring angle and the axle speed true and sensed; it shows
    the fault states and the diagnostics; and every topic it reads is one the live view offers
    by default."""
    layout = json.loads((ROOT / 'config' / 'foxglove' / 'rig_layout.json').read_text())
    panels = _leaves(layout['layout'])
    assert sorted(panels) == sorted(layout['configById'])
    paths = {p['value'] for c in layout['configById'].values() for p in c.get('paths', [])}
    assert {'/derailleur/gear.data', '/derailleur/engaged.data'} <= paths
    assert {'/joint_states.position[1]', '/rbla/truth.position[1]'} <= paths  # spring angle
    assert {'/joint_states.velocity[0]', '/rbla/truth.velocity[0]'} <= paths  # axle speed
    kinds = {p.split('!')[0] for p in panels}
    assert {'Plot', 'StateTransitions', 'RawMessages', 'DiagnosticSummary'} <= kinds
    topics = {c.get('topicPath') or c.get('topicToRender') for c in layout['configById'].values()}
    topics |= {p.split('.')[0] for p in paths}
    offered = {t if t.startswith('/') else f'/{t}'
               for t in next(s for s in LIVE_VIEW_PARAMS if s.name == 'topics').default}
    assert topics - {None} <= offered, topics - offered
