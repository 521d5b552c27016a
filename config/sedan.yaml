# The paper's §5 sedan: an 1150 kg car with the Table 1 RBLA design, driving the EPA city cycle.
# Table 1 "Sedan": R_A 2.23, R_BL 2.04, R_BB 3.35, R_s 0.34, theta_smax 18.8 rad, N_a 53,
# d_s 17.4 mm, D_s 202 mm (rbla_ros/model/sedan.py; test_config checks this file against it).
# Run both nodes with this file; see docs/demos.md.
/**:
  ros__parameters:
    model: sedan
    ratio_a: 2.23
    sprocket_ratios: [2.04, 2.23, 3.35]   # gear 0 = R_BL (launch), 1 = R_A (idle), 2 = R_BB
    spring_ratio: 0.34
    wind_direction: 1                     # paper §3: R_BB > R_A brakes
    brake_gear: 2
    idle_gear: 1
    launch_gear: 0
    shift_travel_rad: 0.0                 # a ratio actuator, not a derailleur: no chain travel
    shift_time_s: 0.05                    # estimate of the actuator's travel time
    control_period_s: 0.1                 # lockstep: the controller answers every 0.1 s
    spring_wire_diameter_m: 0.0174
    spring_coil_diameter_m: 0.202
    spring_active_coils: 53.0
    spring_modulus_pa: 196500000000.0     # ASTM A228, d > 3 mm: 28.5 Mpsi (Shigley Table 10-5)
    spring_angle_limit_rad: 18.8
    spring_stress_limit_pa: 1030000000.0
    vehicle_mass_kg: 1150.0
    wheel_radius_m: 0.31                  # 62 cm wheel diameter (§4)
    wheel_inertia_kg_m2: 3.6              # estimate: four wheels of 0.9 kg·m^2
    carrier_inertia_kg_m2: 0.05           # estimate
    gear_a1_diameter_m: 0.1               # estimates; Table 1 gives no gear sizes
    gear_b1_diameter_m: 0.1
    gear_s1_diameter_m: 0.1
    gear_width_m: 0.025                   # §5
    steel_density_kg_m3: 8050.0           # §5

plant_emulator:
  ros__parameters:
    autostart: true               # false: unconfigured until lifecycle ~/change_state
    drag_enabled: false                   # the paper neglects drag and grade
    drag_coefficient: 0.3
    frontal_area_m2: 2.2
    air_density_kg_m3: 1.225
    grade_rad: 0.0
    cycle_file: ''                        # '' = the packaged EPA UDDS
    timing: lockstep
    rate_hz: 1000.0
    publish_rate_hz: 1000.0
    demand_rate_hz: 100.0
    lockstep_timeout_s: 1.0
    start_subscribers: 1
    max_catchup_steps: 100
    spin_margin_us: 100.0
    realtime_priority: 80                 # wall timing only: lock-step runs unprivileged
    cpu_affinity: ''
    lock_memory: true
    cpu_latency_us: 0                     # PM QoS bound on CPU wake-up while running (root); -1: none
    can_interface: ''
    rig_in_process: false
    can_channel: vcan0
    can_bitrate: 0
    dbc_file: ''
    can_rx_timeout_s: 0.05
    can_failsafe: true           # the rig idles on its own when the controller falls silent (docs/can.md)
    wait_for_controller: false
    commander: /mode_controller  # derailleur/gear is taken from this node only (docs/security.md)
    diagnostics_period_s: 1.0
    fault_file: ''                        # a scenario file (config/scenarios) to inject its faults
    run_for_s: 0.0                        # 0: the run ends with the cycle
    exit_when_finished: false

mode_controller:
  ros__parameters:
    spring_angle_max_rad: 18.8
    spring_angle_empty_rad: 0.0
    charge_margin_rad: 0.1
    slip_margin_rad: 0.0                  # no slip scenario for the variable drive yet
    refill_hysteresis_rad: 0.3
    empty_hysteresis_rad: 0.3
    demand_enter: 0.01                    # m/s^2: the paper engages RB/LA on any slope
    demand_exit: 0.005
    min_dwell_s: 0.05
    min_brake_speed_rad_s: 0.5
    stale_timeout_s: 0.015
    recovery_s: 0.25
    limit_to_demand: true                 # §5: shift towards idle when the spring would do more
    lockstep: true
    supervision: true                     # sensor, spring and derailleur checks (docs/faults.md)
    torque_tolerance_nm: 0.5
    kinematic_tolerance_rad: 0.05
    agreement_threshold_rad: 0.01
    agreement_drift: 0.1
    engage_timeout_s: 0.5
    fault_confirm_s: 0.02
    fault_hold_s: 1.0
    realtime_priority: 60                 # not used with lockstep
    cpu_affinity: ''
    lock_memory: true
    cpu_latency_us: 0                     # PM QoS bound on CPU wake-up while running (root); -1: none
    diagnostics_period_s: 1.0
