"""Programs that start, watch and report on nodes (they may use rclpy).

The demos, the monitor, the process launcher and can_hop.
"""
