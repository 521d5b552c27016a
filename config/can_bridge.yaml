# can_bridge: every parameter at its default (rbla_ros/params/specs.py has the table).
#   controller PC:  can_bridge --ros-args --params-file config/can_bridge.yaml
#   rig side:       can_bridge --ros-args --params-file config/can_bridge.yaml -p side:=rig
#   real adapter:   ... -p channel:=can0   (set the bitrate with ip link; docs/can.md)
can_bridge:
  ros__parameters:
    autostart: true               # false: unconfigured until lifecycle ~/change_state
    idle_gear: 1                  # the GearCommand deactivate sends (the rig's idle_gear)
    interface: socketcan          # socketcan | virtual | udp_multicast | any python-can interface
    channel: vcan0
    bitrate: 0                    # 0: as the interface is set up (SocketCAN: ip link ... bitrate)
    dbc_file: ''                  # '' -> the installed config/rbla_rig.dbc
    side: controller              # controller | rig
    tx_period_s: 0.01             # cyclic GearCommand (controller) / GearStatus (rig)
    rx_timeout_s: 0.05            # silence -> nothing published, /diagnostics ERROR
    counter_tolerance: 1          # 1: no frame may be lost
    reconnect_min_s: 0.1
    reconnect_max_s: 5.0
    raw_log: ''                   # e.g. run1.log (candump) or run1.blf
    heartbeat_period_s: 0.1
    kernel_filters: true          # socketcan: DBC IDs only, in the kernel
    start_subscribers: 1          # controller side: readers before the first gear command
    commander: /mode_controller   # controller side: derailleur/gear from this node only
    realtime_priority: 70         # SCHED_FIFO where allowed, above the controller
    cpu_affinity: ''
    lock_memory: true
    cpu_latency_us: 0             # PM QoS bound on CPU wake-up while running (root); -1: none
    diagnostics_period_s: 1.0
