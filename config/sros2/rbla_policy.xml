<?xml version="1.0" encoding="UTF-8"?>
<!--
  The SROS 2 access-control policy of the rbla_ros HIL graph (docs/security.md), one enclave
  per process.  On a ROS install:

    ros2 security generate_artifacts -k ~/rbla_keystore -p config/sros2/rbla_policy.xml

  makes the keystore, an enclave for each path below and its signed permissions.  Only
  /mode_controller may publish derailleur/gear; only the plant (and, on the CAN topology, the
  controller-side can_bridge, which speaks for the rig there) may publish the sensors.
  test/nodes/test_security.py checks every endpoint the running nodes make against it.
  Names: relative ones are in the node's namespace (here /), ~ is the node's own.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/rbla/mode_controller">
      <profiles>
        <profile ns="/" node="mode_controller">
          <topics publish="ALLOW">
            <topic>derailleur/gear</topic>
            <topic>rbla/mode</topic>
            <topic>rbla/step_ack</topic>
            <topic>/diagnostics</topic>
            <topic>rosout</topic>
            <topic>/parameter_events</topic>
            <topic>~/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>demand</topic>
            <topic>rbla/step_demand</topic>
            <topic>/clock</topic>
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/*</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/rbla/plant_emulator">
      <profiles>
        <profile ns="/" node="plant_emulator">
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>demand</topic>
            <topic>derailleur/engaged</topic>
            <topic>rig/derailleur/engaged</topic>
            <topic>rbla/truth</topic>
            <topic>rbla/faults</topic>
            <topic>rbla/energy</topic>
            <topic>rbla/step_demand</topic>
            <topic>/clock</topic>
            <topic>/diagnostics</topic>
            <topic>rosout</topic>
            <topic>/parameter_events</topic>
            <topic>~/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>derailleur/gear</topic>
            <topic>rig/derailleur/gear</topic>
            <topic>rbla/step_ack</topic>
            <topic>/clock</topic>
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/*</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/rbla/can_bridge">
      <profiles>
        <profile ns="/" node="can_bridge">
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>demand</topic>
            <topic>derailleur/engaged</topic>
            <topic>/diagnostics</topic>
            <topic>rosout</topic>
            <topic>/parameter_events</topic>
            <topic>~/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>derailleur/gear</topic>
            <topic>/clock</topic>
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/*</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/rbla/mcap_logger">
      <profiles>
        <profile ns="/" node="mcap_logger">
          <topics publish="ALLOW">
            <topic>/diagnostics</topic>
            <topic>rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/*</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/*</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/rbla/live_view">
      <profiles>
        <profile ns="/" node="live_view">
          <topics publish="ALLOW">
            <topic>/diagnostics</topic>
            <topic>rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/*</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/*</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
