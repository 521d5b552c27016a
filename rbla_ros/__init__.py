"""rbla_ros: ROS 2 emulator and controller for a mechanical regenerative brake, launch assist."""

from __future__ import annotations

__version__ = '0.1.0'
