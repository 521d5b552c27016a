"""CAN (pure core: cantools and python-can, no ROS).

The DBC codec, link supervision, opening a bus, and the emulated rig's own CAN port.
"""
