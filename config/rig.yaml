# Benchtop RBLA rig of the paper's §6, as run by `plant_emulator` and `mode_controller`.
# Every value is the paper's prototype value or a documented estimate (see docs/paper-notes.md, "Rig model").
# test/core/test_config.py checks that these equal the defaults declared in rbla_ros/params/specs.py.
/**:
  ros__parameters:
    model: rig
    # Gear train: a pair of identical gears (R_A = 1), a 16T axle sprocket driving a 14/16/18T
    # cassette through a bicycle derailleur: R_B = 14/16, 16/16, 18/16.
    ratio_a: 1.0
    sprocket_ratios: [0.875, 1.0, 1.125]
    spring_ratio: 1.0            # the spool sits on the differential carrier
    wind_direction: -1           # the strap winds when R_B < R_A: the prototype brakes in 0.875
    brake_gear: 0
    idle_gear: 1
    launch_gear: 2
    # Store: an extension spring (0.36, 0.72 or 1.44 N/mm) on a 900 mm strap, spool r_d = 184 mm.
    spring_stiffness_n_per_mm: 0.36
    spool_radius_m: 0.184
    strap_length_m: 0.9
    # Derailleur: a shift completes after half an axle turn and at least 20 ms (estimate).
    shift_travel_rad: 3.141592653589793
    shift_time_s: 0.02
    control_period_s: 0.01       # used only with timing: lockstep

plant_emulator:
  ros__parameters:
    autostart: true               # false: unconfigured until lifecycle ~/change_state
    drag_torque_nm: 0.73         # measured idle drag, §6
    inertia_kg_m2: 0.15          # estimate: handle, axle, gears, countershafts
    operator_max_accel_rad_s2: 40.0
    timing: wall                 # real-time thread on absolute deadlines
    rate_hz: 1000.0
    publish_rate_hz: 200.0       # sensor rate; docs/timing.md derives it from the rig
    demand_rate_hz: 100.0
    lockstep_timeout_s: 1.0
    start_subscribers: 1
    max_catchup_steps: 100
    spin_margin_us: 100.0        # spin, not sleep, for the last 100 us before each tick
    realtime_priority: 80        # SCHED_FIFO where allowed (root, CAP_SYS_NICE, rtprio limit)
    cpu_affinity: ''             # e.g. '1' to keep the plant on CPU 1 ('' = any)
    lock_memory: true            # mlockall where allowed (CAP_IPC_LOCK, memlock unlimited)
    cpu_latency_us: 0            # PM QoS bound on CPU wake-up while running (root); -1: none
    can_interface: ''            # e.g. socketcan: the plant is the rig's firmware on the bus
    rig_in_process: false        # true: the rig's loop in a thread of the node, not its own process
    can_channel: vcan0
    can_bitrate: 0
    dbc_file: ''                 # '' = the installed config/rbla_rig.dbc
    can_rx_timeout_s: 0.05
    can_failsafe: true           # the rig idles on its own when the controller falls silent (docs/can.md)
    wait_for_controller: false
    commander: /mode_controller  # derailleur/gear is taken from this node only (docs/security.md)
    # Scripted operator: spin the handle up to 2 rev/s, brake, hold in idle, then let go.
    profile.phase_names: [spin_up, brake, hold, launch]
    profile.drive: [speed, speed, speed, torque]
    profile.value: [12.566370614359172, 12.566370614359172, 12.566370614359172, 0.0]
    profile.demand: [0.0, -2.0, 0.0, 2.0]
    profile.duration_s: [1.0, 7.0, 1.0, 5.0]
    profile.loop: false
    diagnostics_period_s: 1.0
    fault_file: ''               # a scenario file (config/scenarios) to inject its faults
    run_for_s: 0.0               # 0: the run ends when the profile or cycle does
    exit_when_finished: false

mode_controller:
  ros__parameters:
    spring_angle_max_rad: 4.8    # strap limit is 0.9 / 0.184 = 4.891 rad
    spring_angle_empty_rad: 0.0
    charge_margin_rad: 0.05
    slip_margin_rad: 0.2         # room for a chain that slips into the brake gear at full charge (derailleur_slip)
    refill_hysteresis_rad: 0.2
    empty_hysteresis_rad: 0.1
    demand_enter: 0.5
    demand_exit: 0.2
    min_dwell_s: 0.1
    min_brake_speed_rad_s: 0.5
    stale_timeout_s: 0.015        # 3 missed 5 ms sensor periods (requirement: idle within 20 ms)
    recovery_s: 0.25
    limit_to_demand: false
    lockstep: false
    supervision: true            # sensor, spring and derailleur checks (docs/faults.md)
    torque_tolerance_nm: 0.5
    kinematic_tolerance_rad: 0.05
    agreement_threshold_rad: 0.01
    agreement_drift: 0.1
    engage_timeout_s: 0.5
    fault_confirm_s: 0.02
    fault_hold_s: 1.0
    realtime_priority: 60        # below the plant and the bridges; not used with lockstep
    cpu_affinity: ''
    lock_memory: true
    cpu_latency_us: 0            # PM QoS bound on CPU wake-up while running (root); -1: none
    diagnostics_period_s: 1.0
