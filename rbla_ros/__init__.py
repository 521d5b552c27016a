"""rbla_ros: a ROS 2 emulator and controller for a mechanical regenerative brake and launch assist."""

from __future__ import annotations

__version__ = '0.1.0'
