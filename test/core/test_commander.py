"""One commander (rbla_ros.control.commander): sequences and the DDS gate, without ROS.

The expected verdicts follow from one fact each side: a DDS writer numbers its samples 1, 2,
3, ... and never repeats a number; a CAN sender's E2E counter goes up by one per frame modulo
16, skips over lost frames, and repeats on a frame received twice.
"""

from __future__ import annotations

from conftest import ROOT
import pytest

from rbla_ros.can.codec import CanCodec
from rbla_ros.can.link import CanLink, INDISTINGUISHABLE, SECOND_SENDER
from rbla_ros.control.commander import (
    AMBIGUOUS,
    CommanderGate,
    Endpoint,
    endpoint_node,
    fully_qualified,
    OTHER,
    OWN,
    REPEAT,
    Sequences,
    UNKNOWN_NODE,
)
from rbla_ros.errors import ConfigError

ME = Endpoint('/mode_controller', b'\x01' * 16)
STRAY = Endpoint('/stray_publisher', b'\x02' * 16)


def bus(tolerance: int = 1) -> Sequences:
    return Sequences(modulo=16, max_step=tolerance, resync=True, repeats=True)


def verdicts(seq: Sequences, numbers: list[int]) -> list[str]:
    return [seq.classify(n) for n in numbers]


def test_one_sender_with_a_lost_frame_a_duplicate_and_a_wrap_is_one_sender() -> None:
    # 14, 15, 0 wraps; 2 after 0 skips the lost 1 (tolerance 2); 2 again is a duplicate.
    s = bus(tolerance=2)
    assert verdicts(s, [14, 15, 0, 2, 2, 3]) == [OWN, OWN, OWN, OWN, REPEAT, OWN]
    assert not s.two_at_once


def test_a_jump_is_refused_once_then_followed() -> None:
    # 5 -> 11 is six frames lost at tolerance 1: refused (as the E2E check would); 12 goes on
    # from 11 with nothing of 5's between, so the sender itself jumped.
    s = bus()
    assert verdicts(s, [4, 5, 11, 12, 13]) == [OWN, OWN, OTHER, OWN, OWN]
    assert not s.two_at_once


def test_two_senders_interleaved_are_seen_and_the_first_is_followed() -> None:
    # The controller at 3, 4, 5, ...; a second sender at 10, 11, ... between them.  After
    # 10 and then 4 (the first sequence went on), 11 continues the second: two at once.
    s = bus()
    got = verdicts(s, [3, 10, 4, 11, 5, 6, 12, 7])
    assert got == [OWN, OTHER, OWN, OTHER, OWN, OWN, OTHER, OWN]
    assert s.two_at_once
    # Once two are seen, the second sequence is never adopted, even twice in a row.
    assert verdicts(s, [13, 14]) == [OTHER, OTHER]
    assert s.classify(8) == OWN


def test_numbers_that_either_sequence_could_have_sent_are_ambiguous() -> None:
    # The second sequence (1, 2, 3, 4, 5) catches up with the first (4, 5): its 5 is also a
    # repeat of the first's 5, but it continues the known second sequence, so it is theirs.
    # Then 6 is the next of both: either sender's, so neither's.
    s = bus()
    assert verdicts(s, [4, 1, 5, 2, 3, 4, 5]) == [OWN, OTHER, OWN, OTHER, OTHER, OTHER, OTHER]
    assert s.classify(6) == AMBIGUOUS


def test_dds_numbers_never_repeat_so_a_repeat_is_another_writer() -> None:
    s = Sequences(modulo=None, max_step=1, resync=False, repeats=False)
    assert verdicts(s, [3, 3, 4]) == [OWN, OTHER, AMBIGUOUS]


def fresh_gate(*endpoints: Endpoint) -> CommanderGate:
    gate = CommanderGate('/mode_controller')
    gate.graph(list(endpoints))
    return gate


def test_alone_the_commander_is_always_taken() -> None:
    gate = fresh_gate(ME)
    assert [gate.check(n) for n in (1, 2, 3)] == [True, True, True]
    assert gate.describe('/derailleur/gear')[0] == 0


def test_a_stray_is_refused_and_named_and_the_commander_still_taken() -> None:
    # The commander sent 1..3 alone; a stray starts at 1.  Its 1, 2, 3 fall behind or on the
    # commander's 3; its 4 would be the commander's next, but 3 was the stray's, so 4 is
    # either's (ambiguous, refused); its 5 continues nothing; the commander's 4 is taken.
    gate = fresh_gate(ME)
    for n in (1, 2, 3):
        gate.check(n)
    gate.graph([ME, STRAY])
    assert gate.describe('/derailleur/gear') == (
        1, '2 publishers on /derailleur/gear: /stray_publisher besides the commander '
           '/mode_controller')
    assert [gate.check(n) for n in (1, 2, 3, 4, 5)] == [False] * 5
    assert gate.check(4) is True
    level, message = gate.describe('/derailleur/gear')
    assert level == 2 and 'from /stray_publisher' in message and '5 commands dropped' in message
    assert gate.values()['refused_commands'] == 5 and gate.ambiguous == 1
    gate.graph([ME])  # the stray left: OK again, the counts kept
    assert gate.describe('/derailleur/gear')[0] == 0 and gate.refused == 5


def test_a_commander_first_heard_beside_another_publisher_is_not_taken() -> None:
    # Its first number could be either writer's: nothing is taken until the other leaves;
    # then the commander's next number is learned and taken.
    gate = fresh_gate(ME, STRAY)
    assert gate.check(1) is False and gate.ambiguous == 1
    assert gate.describe('/derailleur/gear')[0] == 2
    gate.graph([ME])
    assert gate.check(2) is True


def test_a_second_node_of_the_commanders_name_is_foreign() -> None:
    twin = Endpoint('/mode_controller', b'\x03' * 16)
    gate = fresh_gate(ME)
    gate.check(1)
    gate.graph([ME, twin])
    assert gate.intruders() == ('/mode_controller (a second node of that name)',)
    assert gate.check(1) is False and gate.check(2) is False  # twin's 1; 2 is either's
    assert gate.check(3) is False  # twin's again (2 was ambiguous, so 1 -> 3 is no step)


def test_a_restarted_commander_is_bound_afresh() -> None:
    gate = fresh_gate(ME)
    for n in (1, 2, 3, 4):
        gate.check(n)
    new = Endpoint('/mode_controller', b'\x04' * 16)
    gate.graph([new])  # the old endpoint went, one of the commander's name came
    assert gate.bound == new.gid and gate.check(1) is True


def test_no_commander_on_the_topic_refuses_everything() -> None:
    gate = fresh_gate(STRAY)
    assert gate.check(1) is False
    assert gate.describe('/derailleur/gear')[0] == 2


def test_with_a_publisher_gid_the_check_is_exact() -> None:
    gate = fresh_gate(ME, STRAY)
    assert gate.check(None, gid=ME.gid) is True
    assert gate.check(None, gid=STRAY.gid) is False


def test_a_writer_not_yet_in_the_graph_is_refused_until_its_numbers_are_the_commanders() -> None:
    # Alone in the graph, a number that does not continue the commander's is refused; if the
    # next continues that one, the commander's own numbers jumped, and they are taken again.
    gate = fresh_gate(ME)
    assert [gate.check(n) for n in (5, 6, 1, 2, 3)] == [True, True, False, True, True]


def test_the_gate_is_undecided_until_the_graph_names_the_commander() -> None:
    # Discovery runs apart from the data: a message may come before its writer is in the
    # graph, or before the writer's participant named its node.  Until the commander can be
    # bound, the gate is undecided (the node holds the message and asks again).
    gate = CommanderGate('/mode_controller')
    gate.graph([])
    assert gate.undecided
    gate.graph([Endpoint(endpoint_node(UNKNOWN_NODE, '/'), ME.gid)])  # not named yet
    assert gate.undecided and gate.bound is None
    gate.graph([ME])
    assert not gate.undecided and gate.bound == ME.gid and gate.check(1)
    alone = fresh_gate(STRAY)  # the commander may be on its way: undecided, and if asked, no
    assert alone.undecided and not alone.check(1)


def test_names() -> None:
    assert fully_qualified('mode_controller', '/rig') == '/rig/mode_controller'
    assert fully_qualified('/a/b', '/rig') == '/a/b'
    assert fully_qualified('mode_controller', '/') == '/mode_controller'
    assert endpoint_node('plant', '/') == '/plant'
    assert 'unnamed' in endpoint_node(UNKNOWN_NODE, '_NODE_NAMESPACE_UNKNOWN_')
    with pytest.raises(ConfigError, match='commander'):
        fully_qualified('mode controller', '/')


# -- the bus: the rig side of the CAN link --------------------------------------------------

DBC = ROOT / 'config' / 'rbla_rig.dbc'


@pytest.fixture(scope='module')
def codec() -> CanCodec:
    return CanCodec(DBC)


def command(codec: CanCodec, counter: int, gear: int = 1) -> tuple[int, bytes]:
    frame = codec.encode('GearCommand', {'GearIndex': gear}, counter)
    return frame.frame_id, frame.data


def test_the_rig_follows_one_sender_over_a_lost_frame_and_a_duplicate(codec: CanCodec) -> None:
    # Counters 0..9 every 10 ms, 4 lost, 7 received twice: with tolerance 2, nothing but the
    # duplicate is refused, and no second sender is named.
    link = CanLink(codec, 'rig', rx_timeout_s=0.05, counter_tolerance=2)
    got = [link.receive(*command(codec, c), 0.01 * i) is not None
           for i, c in enumerate([0, 1, 2, 3, 5, 6, 7, 7, 8, 9])]
    assert got == [True] * 7 + [False, True, True]
    assert link.counts['counter'] == 1 and link.counts['second_sender'] == 0
    assert link.sender_fault(0.1) == (0, '')


def test_a_second_sender_is_refused_named_and_forgotten(codec: CanCodec) -> None:
    # The controller at 100 Hz from counter 0; from 0.1 s a second node sends counter 9, 10,
    # ... every 50 ms (gear 0).  Its first frame is a jump (counted as 'counter'); once the
    # controller's sequence went on after it and its own went on, every one of its frames is a
    # second sender's.  Its counters (9 + k) and the controller's (10 + 5k at its k-th frame)
    # never coincide for k < 4 (10 + 5k - 9 - k = 1 + 4k, never 0 mod 16), so none is in
    # doubt.  GearStatus names the cause until it has been quiet for 10 heartbeats (1 s).
    link = CanLink(codec, 'rig', rx_timeout_s=0.05)
    taken: list[int] = []
    t, c = 0.0, 0
    for step in range(27):  # 0.27 s of the controller
        t = step * 0.01
        if link.receive(*command(codec, c % 16), t) is not None:
            taken.append(1)
        c += 1
        if step >= 10 and step % 5 == 0:  # the second sender, at 0.10, 0.15, ... 0.25 s
            k = (step - 10) // 5
            assert link.receive(*command(codec, (9 + k) % 16, gear=0), t + 0.001) is None
    assert taken == [1] * 27  # every controller frame taken
    assert link.counts['counter'] == 1 and link.counts['second_sender'] == 3
    assert link.sender_fault(0.3)[0] == SECOND_SENDER
    frame = link.gear_status(1, 1, 0.3)
    assert frame is not None
    status = codec.decode(frame.frame_id, frame.data)[1]
    assert (status['Fault'], status['FaultCause']) == (1, SECOND_SENDER)
    assert link.sender_fault(1.26)[0] == 0 and not link.senders.two_at_once  # type: ignore[union-attr]


def test_senders_the_rig_cannot_tell_apart_contest_the_link_until_one_is_left(
        codec: CanCodec) -> None:
    # The controller at 4, 5; a second sequence 1, 2, 3, 4 interleaved; then 5 from both
    # ... the first 5 is the second's (it continues 4 -> 5 and repeats the controller's 5);
    # 6 continues both: the rig can no longer tell, the link is contested, every GearCommand
    # is refused ('contested') and FaultCause says so.  When only the controller is left, its
    # unbroken sequence for 1 s (10 heartbeat cycles) ends the contest; the link's own 50 ms
    # RX timeout (no command taken) does not.
    link = CanLink(codec, 'rig', rx_timeout_s=0.05)
    for i, c in enumerate([4, 1, 5, 2, 3, 4, 5]):
        link.receive(*command(codec, c), 0.01 * i)
    assert link.take_contest() == ''
    assert link.receive(*command(codec, 6), 0.07) is None
    assert 'can no longer tell' in link.take_contest() and link.take_contest() == ''
    assert link.sender_fault(0.08)[0] == INDISTINGUISHABLE
    t, c, taken = 0.08, 7, []
    while t < 1.2:
        taken.append(link.receive(*command(codec, c % 16), t) is not None)
        link.check_timeout(t)
        if len(taken) == 40:  # mid-contest: GearStatus says why
            frame = link.gear_status(1, 1, t)
            assert frame is not None
            assert codec.decode(frame.frame_id, frame.data)[1]['FaultCause'] == INDISTINGUISHABLE
        t, c = t + 0.01, c + 1
    assert not any(taken[:99]) and taken[-1]  # 1 s of one sequence, then it is followed
    assert link.counts['contested'] >= 99


def test_a_contest_idles_the_rig_and_it_hears_again_after_rehear_s() -> None:
    from rbla_ros.can.failsafe import FailSafeConfig, RigFailSafe

    safe = RigFailSafe(FailSafeConfig(command_timeout_s=0.05, heartbeat_timeout_s=0.3,
                                      rehear_s=0.3, interlock_rad=4.6, idle_gear=1,
                                      brake_gear=0))
    safe.heard_command(0.0)
    assert safe.contested(0.01, 'two senders') is True and safe.active and safe.trips == 1
    assert not safe.allow(2, 1.0)
    assert safe.contested(0.02, 'two senders') is False  # already idle: no second trip
    for k in range(10):  # heartbeats alone, 1 s of them: no hearing again while contested
        safe.heard_heartbeat(0.1 * k)
        safe.tick(0.1 * k, 1.0, 1)
    assert safe.state == 'silent' and 'two senders' in safe.describe()
    for k in range(32):  # commands again (the contest is over), 0.31 s: past rehear_s
        safe.heard_command(1.0 + 0.01 * k)
        safe.heard_heartbeat(1.0 + 0.01 * k)
        safe.tick(1.0 + 0.01 * k, 1.0, 1)
    assert safe.state == 'following'


def test_the_second_sender_fault_sends_valid_commands_on_its_own_counters(
        codec: CanCodec) -> None:
    # 20 Hz for 1 s from model time 1 s: 20 frames (the first at once), gear 0, counters 5, 6,
    # ... each with a valid E2E CRC for its counter.
    from rbla_ros.faults.bus import BusFaults, BusFrame
    from rbla_ros.faults.spec import parse_faults

    faults = parse_faults([{'kind': 'second_sender', 'start_s': 1.0, 'duration_s': 1.0,
                            'rate_hz': 20, 'counter': 5}])

    def encode(name: str, values: dict[str, float], counter: int) -> BusFrame:
        frame = codec.encode(name, values, counter)
        return BusFrame(name, frame.frame_id, frame.data)

    bus = BusFaults(faults, 1, protected=codec.protected, reencode=lambda f, c: f,
                    encode=encode)
    assert bus.has_second_sender
    sent = [f for k in range(2500) for f in bus.second_sender(k * 0.001, k * 0.001)]
    decoded = [codec.decode(f.frame_id, f.data)[1] for f in sent]
    assert len(sent) == 20 and bus.affected['f0 second_sender'] == 20
    assert [int(d['GearCommand_Counter']) for d in decoded] == [(5 + k) % 16 for k in range(20)]
    assert {d['GearIndex'] for d in decoded} == {0.0}
