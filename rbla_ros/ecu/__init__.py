"""The emulated rig as an ECU: the plant's stepping, one sample record, and its own process.

:mod:`.runner` steps a plant and writes each due sample into a record (:mod:`.record`), the same
in every timing mode.  In wall time the rig runs in a process of its own that never imports
rclpy (:mod:`.process`, started and fed by :mod:`.link`), at SCHED_FIFO where allowed, and hands
its samples to the ROS node through a bounded shared-memory ring (:mod:`.ring`), so that no DDS
publish, GC pause or GIL hold in the node can delay a step.
"""
