"""One commander (rbla_ros.control.commander): sequences and the DDS gate, without ROS.

The expected verdicts follow from one fact each side: a DDS writer numbers its samples 1, 2,
3, ... and never repeats a number; a CAN sender's E2E counter goes up by one per frame modulo
16, skips over lost frames, and repeats on a frame received twice.
"""

from __future__ import annotations

import pytest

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


def test_names() -> None:
    assert fully_qualified('mode_controller', '/rig') == '/rig/mode_controller'
    assert fully_qualified('/a/b', '/rig') == '/a/b'
    assert fully_qualified('mode_controller', '/') == '/mode_controller'
    assert endpoint_node('plant', '/') == '/plant'
    assert 'unnamed' in endpoint_node(UNKNOWN_NODE, '_NODE_NAMESPACE_UNKNOWN_')
    with pytest.raises(ConfigError, match='commander'):
        fully_qualified('mode controller', '/')
