"""bag.replay without ROS: how a bag's samples become steps, and how gear changes compare."""

from __future__ import annotations

from rbla_ros.bag.replay import compare_changes, gear_changes, pair_by_log_time, pair_lockstep

MS = 1_000_000


def test_a_wall_time_bag_pairs_each_sample_with_the_demand_logged_before_it() -> None:
    """Samples at 0, 5, 10, 15 ms, demands logged at 3 and 10 ms: the first sample precedes
    every demand (the controller's start value), a demand logged with a sample counts for it,
    and the duplicate stamp at 15 ms (a re-sent sample) is left out with its log time."""
    samples = [(0, 100, b's0'), (5 * MS, 105, b's1'), (10 * MS, 110, b's2'),
               (15 * MS, 110, b'dup'), (16 * MS, 115, b's3')]
    demands = [(3 * MS, b'd1'), (10 * MS, b'd2')]
    steps, log_of = pair_by_log_time(samples, demands, b'none')
    assert [(s.stamp_ns, s.demand, s.state) for s in steps] == [
        (100, b'none', b's0'), (105, b'd1', b's1'), (110, b'd2', b's2'), (115, b'd2', b's3')]
    assert log_of == {100: 0, 105: 5 * MS, 110: 10 * MS, 115: 16 * MS}


def test_lockstep_pairs_in_order_and_drops_re_sends() -> None:
    steps = pair_lockstep([(0, b'a'), (10, b'b'), (10, b'b again'), (20, b'c')],
                          [b'd0', b'd1', b'd1 again'])
    # The fourth sample has no demand left: it cannot be replayed.
    assert [(s.stamp_ns, s.demand) for s in steps] == [(0, b'd0'), (10, b'd1')]


def test_changes_compare_by_gear_and_time_and_name_the_direction_of_a_shift() -> None:
    recorded = gear_changes([(0, 1), (1 * MS, 1), (100 * MS, 0), (500 * MS, 1)])
    assert recorded == [(0, 1), (100 * MS, 0), (500 * MS, 1)]
    # Within the 50 ms tolerance: no difference.
    assert compare_changes(recorded, [(0, 1), (140 * MS, 0), (460 * MS, 1)], 0, 50 * MS) == []
    # The stop moved 200 ms earlier; an extra idle-and-back appeared; the first gear differs.
    diffs = compare_changes(recorded, [(0, 2), (100 * MS, 0), (200 * MS, 1), (250 * MS, 0),
                                       (300 * MS, 1)], 0, 50 * MS)
    text = [str(d) for d in diffs]
    assert text[0].endswith('recorded first gear 1, replayed first gear 2')
    assert 'recorded change to gear 1, replayed the same change 300.0 ms earlier' in text[1]
    assert text[2].endswith('recorded no such change, replayed change to gear 0')
    assert text[3].endswith('recorded no such change, replayed change to gear 1')
    assert len(diffs) == 4
