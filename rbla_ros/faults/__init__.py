"""Seeded, scheduled fault injection on the emulated rig and its bus (pure: no rclpy)."""
