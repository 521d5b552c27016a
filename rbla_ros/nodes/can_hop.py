"""can_hop: both can_bridge sides in one process, joined by a python-can virtual bus.

For a PC with no CAN at all (no vcan0, no network namespace): the rig side bridges the rig's
ROS domain and the controller side the controller's, so ``plant_emulator`` and
``mode_controller`` still see each other only through CAN frames.  The frames are real
python-can messages packed by cantools from the DBC, on an in-process virtual bus; only the
kernel is missing from the hop.  Each side is the same ``CanBridge`` node that ``can_bridge``
runs, in its own rclpy context with its own ``ROS_DOMAIN_ID``.

    can_hop --rig-domain 11 --controller-domain 10 [--params-file config/can_bridge.yaml]
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from rbla_ros.errors import ConfigError
from rbla_ros.nodes.can_bridge import CanBridge
from rbla_ros.nodes.common import prepare_environment, SWITCH_INTERVAL_S
from rbla_ros.params import CAN_BRIDGE_PARAMS, load_params_file


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``can_hop``: 0 after SIGINT/SIGTERM, 2 for refused parameters."""
    parser = argparse.ArgumentParser(prog='can_hop', description=__doc__.splitlines()[0])
    parser.add_argument('--rig-domain', type=int, required=True,
                        help='ROS_DOMAIN_ID of plant_emulator (the rig side)')
    parser.add_argument('--controller-domain', type=int, required=True,
                        help='ROS_DOMAIN_ID of mode_controller (the controller side)')
    parser.add_argument('--channel', default='rbla_can_hop', help='virtual bus channel name')
    parser.add_argument('--params-file', default=None,
                        help="can_bridge parameters for both sides (its 'can_bridge' section); "
                             'interface, channel and side are set here')
    args = parser.parse_args(argv)
    for name in ('rig_domain', 'controller_domain'):
        if not 0 <= getattr(args, name) <= 232:
            print(f'can_hop: --{name.replace("_", "-")} must be 0 … 232', file=sys.stderr)
            return 2
    prepare_environment()
    try:
        base = (load_params_file(args.params_file, 'can_bridge', CAN_BRIDGE_PARAMS)
                if args.params_file else {})
    except ConfigError as err:
        print(f'[rbla_ros] invalid parameter {err}', file=sys.stderr, flush=True)
        return 2
    # Four threads share one GIL here (two executors, two receive threads).  At CPython's
    # default 5 ms switch interval a frame could wait that long for a busy thread to yield,
    # a third of the controller's 15 ms staleness limit.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    sides = (('rig', args.rig_domain), ('controller', args.controller_domain))
    contexts: list[Context] = []
    nodes: list[CanBridge] = []
    threads: list[threading.Thread] = []
    try:
        for side, domain in sides:
            context = Context()
            rclpy.init(context=context, domain_id=domain,
                       signal_handler_options=SignalHandlerOptions.NO)
            contexts.append(context)
            values = dict(base, side=side, interface='virtual', channel=args.channel)
            node = CanBridge(context=context, name=f'can_bridge_{side}',
                             parameter_overrides=[Parameter(k, value=v)
                                                  for k, v in values.items()])
            nodes.append(node)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            thread = threading.Thread(target=_spin, args=(executor, stop), daemon=True,
                                      name=f'spin_{side}')
            thread.start()
            threads.append(thread)
        print(f'can_hop: rig domain {args.rig_domain} <-> virtual bus {args.channel!r} <-> '
              f'controller domain {args.controller_domain}', flush=True)
        stop.wait()
    except ConfigError as err:
        print(f'[rbla_ros] invalid parameter {err}', file=sys.stderr, flush=True)
        return 2
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=2.0)
        for node in nodes:
            node.destroy_node()
        for context in contexts:
            context.try_shutdown()
    return 0


def _spin(executor: SingleThreadedExecutor, stop: threading.Event) -> None:
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)


if __name__ == '__main__':
    raise SystemExit(main())
