"""The ROS graph's names, and the one encoding of the lock-step answer (pure: no rclpy).

Every node, app, bench and test takes topic and joint names from here, so a rename is one edit.
Relative names resolve in the node's namespace; the two absolute ones are ROS conventions.
"""

from __future__ import annotations

from rbla_ros.errors import FrameError

# Topics.
JOINT_STATES = 'joint_states'   #: sensor_msgs/JointState, the rig's or sedan's sensors
DEMAND = 'demand'               #: std_msgs/Float64, the operator's or driver's demand
ENERGY = 'rbla/energy'          #: std_msgs/Float64MultiArray, the energy accounts
GEAR = 'derailleur/gear'        #: std_msgs/UInt8, the commanded gear (latched)
ENGAGED = 'derailleur/engaged'  #: std_msgs/UInt8, the gear the chain is on (latched)
MODE = 'rbla/mode'              #: std_msgs/String, the controller's mode and reason (latched)
STEP_ACK = 'rbla/step_ack'      #: std_msgs/Header, lock-step: the answer to one sample
STEP_DEMAND = 'rbla/step_demand'  #: sensor_msgs/JointState, lock-step: one step's demand
TRUTH = 'rbla/truth'            #: sensor_msgs/JointState, the model's own state (with faults)
FAULTS = 'rbla/faults'          #: diagnostic_msgs/DiagnosticArray, injected faults (with faults)
CLOCK = '/clock'                #: rosgraph_msgs/Clock, sim time in lock-step and replay
DIAGNOSTICS = '/diagnostics'    #: diagnostic_msgs/DiagnosticArray

#: Each topic's type, as ROS names it (``pkg/msg/Type``): the live view advertises these
#: before any client can connect (see rbla_ros.apps.live_view).
TYPES = {
    JOINT_STATES: 'sensor_msgs/msg/JointState', DEMAND: 'std_msgs/msg/Float64',
    ENERGY: 'std_msgs/msg/Float64MultiArray', GEAR: 'std_msgs/msg/UInt8',
    ENGAGED: 'std_msgs/msg/UInt8', MODE: 'std_msgs/msg/String',
    STEP_ACK: 'std_msgs/msg/Header', STEP_DEMAND: 'sensor_msgs/msg/JointState',
    TRUTH: 'sensor_msgs/msg/JointState', FAULTS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock', DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}

# Joint names in joint_states (the handle only on the rig) and in rbla/step_demand.
AXLE = 'axle'
SPRING = 'spring'
HANDLE = 'handle'
#: The derailleur's own sensor: position = engaged gear index, velocity = 1 while shifting.
DERAILLEUR = 'derailleur'
DEMAND_JOINT = 'demand'

#: ``frame_id`` of the lock-step hand-shake on rbla/step_ack: the controller is listening.
READY = 'ready'


def encode_ack(gear: int | None) -> str:
    """The ``frame_id`` of a step answer: the gear index, or READY for the hand-shake."""
    return READY if gear is None else str(int(gear))


def decode_ack(frame_id: str) -> int | None:
    """The gear of a step answer's ``frame_id``, None for the READY hand-shake.

    Raises:
        FrameError: if it is neither READY nor a gear index 0-254.

    """
    if frame_id == READY:
        return None
    if not frame_id.isdigit() or int(frame_id) > 254:
        raise FrameError('ack', f'rbla/step_ack frame_id {frame_id!r} is neither '
                         f'{READY!r} nor a gear index 0-254')
    return int(frame_id)
