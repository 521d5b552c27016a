"""The DDS environment the project chooses, the shipped profile, and the transport probe."""

from __future__ import annotations

import os
from pathlib import Path
import xml.etree.ElementTree as ET

from conftest import ROOT
import pytest

from rbla_ros.middleware import environment, transports
from rbla_ros.middleware.environment import choose, PROFILE, RANGE

XML = ROOT / 'config' / 'fastdds_loopback.xml'
NS = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_the_default_is_system_default_with_the_loopback_profile() -> None:
    env = {'ROS_STATIC_PEERS': '10.0.0.7', 'FASTDDS_BUILTIN_TRANSPORTS': 'SHM', 'HOME': '/root'}
    choice = choose(env, profile=XML)
    assert choice.kind == 'profile'
    choice.apply(env)
    # The peers and built-in transports would add what the profile leaves out: they go.
    assert env == {RANGE: 'SYSTEM_DEFAULT', PROFILE: str(XML), 'HOME': '/root'}
    again = choose(env, profile=XML)  # applied once, the next process sees the same choice
    assert again.kind == 'profile' and again.set == {RANGE: 'SYSTEM_DEFAULT', PROFILE: str(XML)}


@pytest.mark.parametrize('env, expected', [
    ({RANGE: 'LOCALHOST'}, {RANGE: 'LOCALHOST'}),
    ({RANGE: 'SUBNET', PROFILE: '/etc/rig.xml'}, {RANGE: 'SUBNET'}),
    # A profile of the user's and no range: SYSTEM_DEFAULT, so that the profile governs.
    ({PROFILE: '/etc/rig.xml'}, {RANGE: 'SYSTEM_DEFAULT'}),
    # The legacy switch is the user's choice of LOCALHOST: nothing is added to it.
    ({'ROS_LOCALHOST_ONLY': '1'}, {}),
])
def test_the_users_choice_wins(env: dict[str, str], expected: dict[str, str]) -> None:
    choice = choose(env, profile=XML)
    assert choice.kind == 'user' and choice.set == expected and choice.unset == ()
    before = dict(env)
    choice.apply(env)
    assert env == {**before, **expected}


def test_without_the_profile_the_fallback_is_localhost_never_system_default(
        tmp_path: Path) -> None:
    for missing in (None, tmp_path / 'gone.xml'):
        choice = choose({}, profile=missing)
        assert choice.kind == 'localhost' and choice.set == {RANGE: 'LOCALHOST'}
        assert 'not found' in choice.describe() and 'shared memory' in choice.describe()


def test_the_installed_lookup_finds_the_profile() -> None:
    choice = choose({})
    assert choice.kind == 'profile'
    assert Path(choice.set[PROFILE]).name == environment.PROFILE_NAME


def test_the_profile_is_udpv4_on_lo_with_no_multicast() -> None:
    """What ROS-ON-PIP.md's recipe asks of the profile, read from the XML itself."""
    root = ET.parse(XML).getroot()
    descriptors = root.findall('.//d:transport_descriptor', NS)
    assert len(descriptors) == 1
    (desc,) = descriptors
    assert desc.findtext('d:type', namespaces=NS) == 'UDPv4'
    assert [i.get('name') for i in desc.findall('.//d:allowlist/d:interface', NS)] == ['lo']
    assert desc.findtext('d:maxInitialPeersRange', namespaces=NS) == '32'
    (participant,) = root.findall('.//d:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find('d:rtps', NS)
    assert rtps is not None
    assert rtps.findtext('d:useBuiltinTransports', namespaces=NS) == 'false'
    assert [t.text for t in rtps.findall('d:userTransports/d:transport_id', NS)] == [
        desc.findtext('d:transport_id', namespaces=NS)]
    for where in ('d:defaultUnicastLocatorList', 'd:builtin/d:metatrafficUnicastLocatorList',
                  'd:builtin/d:initialPeersList'):
        addresses = [a.text for a in rtps.findall(f'{where}/d:locator/d:udpv4/d:address', NS)]
        assert addresses == ['127.0.0.1'], where
    assert not [e for e in root.iter() if 'ulticast' in e.tag.split('}')[1]
                and 'Unicast' not in e.tag], 'a multicast locator'


def _fake_proc(tmp_path: Path, *, udp: list[str], udp6: list[str], fds: dict[str, str],
               maps: list[str]) -> Path:
    proc = tmp_path / 'proc'
    (proc / '77' / 'net').mkdir(parents=True)
    head = ('  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid'
            '  timeout inode\n')
    (proc / '77' / 'net' / 'udp').write_text(head + '\n'.join(udp) + '\n')
    (proc / '77' / 'net' / 'udp6').write_text(head + '\n'.join(udp6) + '\n')
    (proc / '77' / 'fd').mkdir()
    for name, target in fds.items():
        os.symlink(target, proc / '77' / 'fd' / name)
    (proc / '77' / 'maps').write_text('\n'.join(maps) + '\n')
    return proc


def test_the_probe_reads_sockets_and_segments_from_proc(tmp_path: Path) -> None:
    """Fields laid out as the kernel prints them (net/ipv4/udp.c: address as the 32-bit word in
    host order, port in hex; inode the 10th field).  127.0.0.1:7410 is 0100007F:1CF2,
    0.0.0.0:7400 is 00000000:1CE8, 192.0.2.2:40000 is 020200C0:9C40, ::1:7411 is
    00000000000000000000000001000000:1CF3."""
    line = ('  {n}: {addr} 00000000:0000 07 00000000:00000000 00:00000000 00000000     0'
            '        0 {inode} 2 0000 0')
    proc = _fake_proc(
        tmp_path,
        udp=[line.format(n=0, addr='0100007F:1CF2', inode=101),
             line.format(n=1, addr='00000000:1CE8', inode=102),
             line.format(n=2, addr='020200C0:9C40', inode=103),
             line.format(n=3, addr='0100007F:1CF4', inode=999)],  # another process's socket
        udp6=[line.format(n=0, addr='00000000000000000000000001000000:1CF3', inode=104)],
        fds={'3': 'socket:[101]', '4': 'socket:[102]', '5': 'socket:[103]', '6': 'socket:[104]',
             '7': '/dev/null', '8': 'pipe:[5]'},
        maps=['7f00-7f10 rw-s 00000000 00:1a 11 /dev/shm/fastrtps_1a2b3c',
              '7f10-7f20 rw-s 00000000 00:1a 11 /dev/shm/fastrtps_1a2b3c',  # one file twice
              '7f20-7f30 rw-s 00000000 00:1a 12 /dev/shm/fastrtps_port7413',
              '7f30-7f40 r-xp 00000000 08:01 13 /usr/lib/libc.so.6'])
    got = transports.probe(77, proc=proc)
    assert got.shm_segments == 2
    assert got.udp_sockets == (('0.0.0.0', 7400), ('127.0.0.1', 7410), ('192.0.2.2', 40000),
                               ('::1', 7411))
    assert got.non_loopback == (('0.0.0.0', 7400), ('192.0.2.2', 40000))
    assert got.describe() == 'shared memory + UDP on 0.0.0.0, 192.0.2.2'
    clean = transports.Transports(0, (('127.0.0.1', 7410), ('::1', 7411)))
    assert clean.describe() == 'UDP loopback' and clean.values()['dds_udp_non_loopback'] == 'none'


def test_the_cached_probe_asks_again_only_after_its_age() -> None:
    probe = transports.CachedProbe(max_age_ns=1000)
    first = probe.get(0)
    assert probe.get(999) is first
    assert probe.get(1000) is not first
