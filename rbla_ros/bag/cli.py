"""rbla_bag: inspect and recover rosbag2 MCAP bags, without ROS.

    rbla_bag info BAG              topics, types, counts, QoS, and whether the bag is whole
    rbla_bag recover BAG [-o OUT]  rewrite what a crash left into a closed bag (OUT is new)

Exit status: 0 when the bag reads to its end, 1 when it is damaged (what could be read is
reported, or rewritten by ``recover``), 2 for a missing or unusable input.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from rbla_ros.bag.format import bag_topics, read_bag, ReadResult, recover
from rbla_ros.errors import BagError


def info(path: Path) -> int:
    """Print a table of the bag's topics; read it to the end to say whether it is whole."""
    topics = bag_topics(path)
    result = ReadResult()
    first = last = None
    for message in read_bag(path, result):
        first = message.log_time_ns if first is None else first
        last = message.log_time_ns
    counts: dict[str, int] = {}
    for topic in result.topics.values():
        counts[topic.name] = topic.message_count
    print(f'bag: {path}')
    if first is not None and last is not None:
        print(f'messages: {result.messages}, {first * 1e-9:.3f} s to {last * 1e-9:.3f} s '
              f'({(last - first) * 1e-9:.3f} s)')
    print(f'{"topic":32} {"type":36} {"count":>8}  qos')
    for name, topic in sorted(topics.items()):
        qos = topic.qos[0].to_yaml() if topic.qos else {}
        print(f'{name:32} {topic.type:36} {counts.get(name, 0):8d}  '
              f'{qos.get("reliability", "?")}/{qos.get("durability", "?")}/'
              f'depth {qos.get("depth", "?")}')
    if result.error is not None:
        print(f'error: {result.error}', file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rbla_bag``."""
    parser = argparse.ArgumentParser(prog='rbla_bag', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', required=True)
    p_info = sub.add_parser('info', help='topics, counts and integrity of a bag')
    p_info.add_argument('bag', type=Path)
    p_rec = sub.add_parser('recover', help='rewrite a crashed bag into a closed one')
    p_rec.add_argument('bag', type=Path)
    p_rec.add_argument('-o', '--output', type=Path, default=None,
                       help='new bag directory (default: BAG_recovered); never overwritten')
    args = parser.parse_args(argv)
    try:
        if args.command == 'info':
            return info(args.bag)
        done = recover(args.bag, args.output)
    except BagError as err:
        print(f'rbla_bag: {err}', file=sys.stderr)
        return 2
    print(f'recovered {done.messages} messages from {done.files} file(s) into {done.output}/')
    for error in done.errors:
        print(f'  lost from here on: {error}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
