"""can_hop: the emulated rig and the controller-side can_bridge in one process, on a virtual bus.

For a PC with no CAN at all (no vcan0, no network namespace).  ``plant_emulator`` runs here with
its own CAN port on a python-can virtual bus, as the rig's firmware would, in the rig's ROS
domain; the controller-side ``CanBridge`` bridges the bus to the controller's domain.  So
``mode_controller`` sees the plant only through CAN frames: real python-can messages packed by
cantools from the DBC; only the kernel is missing from the hop.  Everything after ``--`` is the
plant's ``--ros-args`` (its params files).

    can_hop --rig-domain 11 --controller-domain 10 -- --ros-args --params-file config/rig.yaml

Without plant arguments it runs both can_bridge sides instead (the plant then runs as a ROS
node on the rig domain behind ``side: rig``, whose node is ``/can_bridge_rig``: give the plant
``commander:=/can_bridge_rig``, or it refuses the bridge's gear commands).  Exits 0 after
SIGINT/SIGTERM, 2 for refused parameters, 1 if a node's thread died.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import signal
import sys
import threading
from types import FrameType

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from rbla_ros.control import realtime
from rbla_ros.errors import ConfigError
from rbla_ros.nodes.can_bridge import CanBridge
from rbla_ros.nodes.common import prepare_environment, SWITCH_INTERVAL_S
from rbla_ros.nodes.plant_emulator import PlantEmulator
from rbla_ros.params.specs import CAN_BRIDGE_PARAMS, load_params_file


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``can_hop``."""
    argv = sys.argv[1:] if argv is None else argv
    plant_args: list[str] = []
    if '--' in argv:
        at = argv.index('--')
        argv, plant_args = argv[:at], argv[at + 1:]
    parser = argparse.ArgumentParser(prog='can_hop', description=__doc__.splitlines()[0])
    parser.add_argument('--rig-domain', type=int, required=True,
                        help='ROS_DOMAIN_ID of the rig side (plant_emulator)')
    parser.add_argument('--controller-domain', type=int, required=True,
                        help='ROS_DOMAIN_ID of mode_controller (the controller side)')
    parser.add_argument('--channel', default='rbla_can_hop', help='virtual bus channel name')
    parser.add_argument('--start-subscribers', type=int, default=1,
                        help="the controller-side bridge's start_subscribers")
    parser.add_argument('--params-file', default=None,
                        help="can_bridge parameters (its 'can_bridge' section); interface, "
                             'channel and side are set here')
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
    # Several threads share one GIL here.  At CPython's default 5 ms switch interval a frame
    # could wait that long for a busy thread to yield, a third of the staleness limit.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    contexts: list[Context] = []
    nodes: list[Node] = []
    threads: list[threading.Thread] = []
    bus = {'interface': 'virtual', 'channel': args.channel}

    def start(domain: int, make: Callable[..., Node] | None, ros_args: list[str] | None = None,
              **values: object) -> None:
        context = Context()
        rclpy.init(args=['can_hop'] + (ros_args or []), context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        contexts.append(context)
        overrides = [Parameter(k, value=v) for k, v in values.items()]
        if make is None:
            node: Node = CanBridge(context=context, name=f'can_bridge_{values["side"]}',
                                   parameter_overrides=overrides)
        else:
            node = make(context=context, parameter_overrides=overrides)
        nodes.append(node)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        thread = threading.Thread(target=_spin, args=(executor, context, stop), daemon=True,
                                  name=f'spin_{node.get_name()}')
        thread.start()
        threads.append(thread)

    try:
        start(args.controller_domain, None, **dict(base, side='controller', **bus,
                                                   start_subscribers=args.start_subscribers))
        if plant_args:
            start(args.rig_domain, PlantEmulator, plant_args, can_interface='virtual',
                  can_channel=args.channel)
            what = 'plant_emulator on CAN'
        else:
            start(args.rig_domain, None, **dict(base, side='rig', **bus))
            what = 'can_bridge side rig'
        realtime.GC.freeze()
        print(f'can_hop: {what} (domain {args.rig_domain}) <-> virtual bus {args.channel!r} '
              f'<-> can_bridge side controller (domain {args.controller_domain})', flush=True)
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
    failed = [n for n in nodes if getattr(n, 'exit_status', lambda: 0)()]
    return 1 if failed else 0


def _spin(executor: SingleThreadedExecutor, context: Context, stop: threading.Event) -> None:
    while not stop.is_set() and context.ok():
        executor.spin_once(timeout_sec=0.05)
    stop.set()  # a node that shut its context down (a thread died) ends the process


if __name__ == '__main__':
    raise SystemExit(main())
