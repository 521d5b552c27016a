"""Opening and closing a python-can bus, as can_bridge and the plant's own CAN port both do."""

from __future__ import annotations

from typing import Any

import can

from rbla_ros.can.codec import CanCodec

#: What opening a bus can raise (a missing interface, a bad channel, no such adapter).
OPEN_ERRORS = (can.CanError, OSError, ValueError, ImportError)


def open_bus(bus_args: dict[str, Any], codec: CanCodec, *, kernel_filters: bool) -> can.BusABC:
    """A bus from ``bus_args``; on socketcan with ``kernel_filters``, filtered to the DBC's IDs.

    Kernel filters keep other frames from waking the process (error frames still do;
    python-can asks for all of them).  On interfaces where filtering would be done in Python
    anyway, and without kernel filters, every frame is taken, so unknown IDs are counted.

    Raises:
        One of OPEN_ERRORS if the bus cannot be opened.

    """
    bus = can.Bus(**bus_args)
    if bus_args['interface'] == 'socketcan' and kernel_filters:
        bus.set_filters([{'can_id': i, 'can_mask': 0x7FF, 'extended': False}
                         for i in codec.frame_ids])
    return bus


def shutdown_quietly(bus: can.BusABC | None) -> None:
    """Close a bus that is being replaced because it failed; its own errors are moot."""
    if bus is None:
        return
    try:
        bus.shutdown()
    except (can.CanError, OSError):
        pass
