"""Bags (pure core).

The rosbag2 MCAP format, the replay logic and the ``rbla_bag`` command line.
"""
