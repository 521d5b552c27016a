"""Every node parameter in one table, and the builders from flat values to core objects.

The table is pure data: the nodes turn each :class:`ParamSpec` into an rclpy
``ParameterDescriptor`` with its range, docs/parameters.md's table is checked against it, and
``config/rig.yaml`` is checked to hold the same defaults.  Ranges here are the per-parameter
bounds rclpy enforces by itself; the builders add the checks that involve several parameters.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import math
from typing import Union

from rbla_ros.control.policy import PolicyConfig
from rbla_ros.control.supervision import SupervisionConfig
from rbla_ros.errors import ConfigError
from rbla_ros.model import design
from rbla_ros.model.cycle import DriveCycle, load_cycle
from rbla_ros.model.drivetrain import Transmission
from rbla_ros.model.rig import OperatorProfile, RigConfig
from rbla_ros.model.sedan import SEDAN
from rbla_ros.model.springs import StrapSpring, TorsionSpring
from rbla_ros.model.vehicle import VehicleConfig

ParamValue = Union[bool, int, float, str, list[float], list[int], list[str]]


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Attributes:
        name: the ROS parameter name.
        default: its default (also its type).
        unit: unit shown in the description, '-' for none.
        description: what it is.
        low, high: inclusive range for numbers (None: unbounded).
        read_only: True if it can only be set at start-up.

    """

    name: str
    default: ParamValue
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True


def _spec(name: str, default: ParamValue, unit: str, description: str, low: float | None = None,
          high: float | None = None, *, read_only: bool = True) -> ParamSpec:
    return ParamSpec(name, default, unit, description, low, high, read_only)


#: The model a node runs: ``rig`` (the §6 benchtop prototype) or ``sedan`` (§5, Table 1).
MODEL = _spec('model', 'rig', '-', "plant model: 'rig' (benchtop §6) or 'sedan' (Table 1 on the "
              'EPA city cycle)')

#: The idle gear: the plant's and the controller's, and what a CAN bridge's deactivate sends.
IDLE_GEAR = _spec('idle_gear', 1, '-', 'gear index whose ratio equals R_A', 0, 254)

#: Whose derailleur/gear commands a node takes: the plant's and the controller-side bridge's.
COMMANDER = _spec('commander', '/mode_controller', '-', 'fully qualified name of the node whose '
                  "derailleur/gear commands are taken (a relative name is in this node's "
                  'namespace); a command from any other publisher is dropped, counted and '
                  'named on /diagnostics (docs/security.md)')

#: The gear train, shared by both models and both nodes (``/**`` in the YAML files).
GEARING = (
    _spec('ratio_a', 1.0, '-', 'R_A, fixed countershaft-A ratio', 0.01, 100.0),
    _spec('sprocket_ratios', [0.875, 1.0, 1.125], '-',
          'R_B of each gear, indexed by gear number (rig: 16T axle sprocket / 14-16-18T '
          'cassette)'),
    _spec('spring_ratio', 1.0, '-', 'R_s = theta_s / theta_D (1: spool on the carrier)',
          0.01, 100.0),
    _spec('wind_direction', -1, '-',
          '+1: spring winds when R_B > R_A (paper §3); -1: when R_B < R_A (prototype §6)',
          -1, 1),
    _spec('brake_gear', 0, '-', 'gear index used for regenerative braking', 0, 254),
    IDLE_GEAR,
    _spec('launch_gear', 2, '-', 'gear index used for launch assist', 0, 254),
    _spec('shift_travel_rad', math.pi, 'rad', 'axle rotation a ratio change needs', 0.0, 100.0),
    _spec('shift_time_s', 0.02, 's', 'minimum time a ratio change takes', 0.0, 10.0),
)

#: The lockstep control period, shared: the plant steps it between answers, and the controller
#: adds it to its look-ahead because it cannot act inside it.
SHARED_LOOP = (
    _spec('control_period_s', 0.01, 's', 'lockstep: model time between controller answers',
          1e-4, 10.0),
)

#: The rig's store, for both nodes.
RIG_STORE = (
    _spec('spring_stiffness_n_per_mm', 0.36, 'N/mm',
          'extension spring stiffness k (0.36, 0.72 or 1.44 on the rig)', 1e-6, 1e6),
    _spec('spool_radius_m', 0.184, 'm', 'spool radius r_d', 1e-4, 10.0),
    _spec('strap_length_m', 0.9, 'm', 'strap length that can be wound', 1e-4, 100.0),
)

#: The sedan's spring and running gear, for both nodes (defaults: model/sedan.py's SEDAN).
SEDAN_HARDWARE = (
    _spec('spring_wire_diameter_m', SEDAN.wire_diameter_m, 'm', 'd_s, spring wire diameter',
          1e-4, 1.0),
    _spec('spring_coil_diameter_m', SEDAN.coil_diameter_m, 'm', 'D_s, mean coil diameter',
          1e-3, 10.0),
    _spec('spring_active_coils', SEDAN.active_coils, '-', 'N_a, active coils', 1.0, 10000.0),
    _spec('spring_modulus_pa', SEDAN.modulus_pa, 'Pa',
          "E of the wire (ASTM A228 music wire, d > 3 mm: 28.5 Mpsi, Shigley's Table 10-5)",
          1e6, 1e13),
    _spec('spring_angle_limit_rad', SEDAN.spring_angle_limit_rad, 'rad',
          "theta_smax, the spring's hard limit", 1e-3, 1e4),
    _spec('spring_stress_limit_pa', SEDAN.stress_limit_pa, 'Pa',
          'endurance limit sigma at theta_smax (§5: 1030 MPa for A228)', 1e6, 1e12),
    _spec('vehicle_mass_kg', SEDAN.mass_kg, 'kg', 'm_c', 1.0, 1e6),
    _spec('wheel_radius_m', SEDAN.wheel_radius_m, 'm', 'r_w (a 62 cm wheel diameter, §4)',
          0.01, 10.0),
    _spec('wheel_inertia_kg_m2', SEDAN.wheel_inertia_kg_m2, 'kg·m^2',
          'J_w, all four wheels (estimate: 4 x 0.9)', 0.0, 1e4),
    _spec('carrier_inertia_kg_m2', SEDAN.carrier_inertia_kg_m2, 'kg·m^2',
          'J_D, differential carrier (estimate)', 0.0, 1e4),
    _spec('gear_a1_diameter_m', SEDAN.gear_a1_diameter_m, 'm',
          'd_A1, fixed-ratio input gear (estimate)', 1e-3, 10.0),
    _spec('gear_b1_diameter_m', SEDAN.gear_b1_diameter_m, 'm',
          'd_B1, variable-ratio input sheave (estimate)', 1e-3, 10.0),
    _spec('gear_s1_diameter_m', SEDAN.gear_s1_diameter_m, 'm',
          'd_s1, carrier storage gear (estimate)', 1e-3, 10.0),
    _spec('gear_width_m', SEDAN.gear_width_m, 'm', 'w_g, gear and sheave width (§5)',
          1e-3, 1.0),
    _spec('steel_density_kg_m3', SEDAN.steel_density_kg_m3, 'kg/m^3', 'rho of the gears (§5)',
          1.0, 1e5),
)

#: Vehicle road load and the cycle, plant only.
SEDAN_ROAD = (
    _spec('drag_enabled', False, '-', 'add the aerodynamic drag of Eq. (2) (paper: off)'),
    _spec('drag_coefficient', 0.3, '-', 'C_D', 0.0, 5.0),
    _spec('frontal_area_m2', 2.2, 'm^2', 'S', 0.0, 100.0),
    _spec('air_density_kg_m3', 1.225, 'kg/m^3', 'rho_a', 0.01, 10.0),
    _spec('grade_rad', 0.0, 'rad', 'road grade psi of Eq. (1) (paper: 0)', -0.5, 0.5),
    _spec('cycle_file', '', '-', "time_s,speed_mph CSV, or udds or hwfet; '' for the EPA UDDS"),
)

#: The rig's operator and mechanics, plant only.
RIG_PLANT = (
    _spec('drag_torque_nm', 0.73, 'N·m', 'baseline mechanism drag at the axle', 0.0, 1000.0),
    _spec('inertia_kg_m2', 0.15, 'kg·m^2', 'lumped axle inertia (estimate)', 1e-6, 1000.0),
    _spec('operator_max_accel_rad_s2', 40.0, 'rad/s^2',
          'fastest the operator changes handle speed', 1e-3, 1e5),
    _spec('profile.phase_names', ['spin_up', 'brake', 'hold', 'launch'], '-',
          'operator phase names'),
    _spec('profile.drive', ['speed', 'speed', 'speed', 'torque'], '-',
          "per phase: 'speed' (value = handle speed) or 'torque' (value = handle torque)"),
    _spec('profile.value', [4.0 * math.pi, 4.0 * math.pi, 4.0 * math.pi, 0.0], 'rad/s | N·m',
          'per phase: handle speed or handle torque'),
    _spec('profile.demand', [0.0, -2.0, 0.0, 2.0], 'rad/s^2',
          'per phase: requested axle acceleration (< 0 brake, > 0 launch)'),
    _spec('profile.duration_s', [1.0, 7.0, 1.0, 5.0], 's', 'per phase: duration'),
    _spec('profile.loop', False, '-', 'repeat the profile instead of releasing the handle'),
)

def _realtime(role: str, priority: int, *, lock: bool, latency: int = 0,
              how: str = 'SCHED_RR for its threads') -> tuple[ParamSpec, ...]:
    """The scheduling a node asks for (control.realtime); refused parts fall back cleanly."""
    return (
        _spec('realtime_priority', priority, '-',
              f'real-time priority of the {role}, {how} (0: normal '
              'scheduling); needs root, '
              'CAP_SYS_NICE or an rtprio limit, and falls back to normal scheduling without',
              0, 99),
        _spec('cpu_affinity', '', '-', "CPUs the process may run on, e.g. '1' or '0,1' ('': "
              'all)'),
        _spec('lock_memory', lock, '-', 'mlockall the process (needs CAP_IPC_LOCK or an '
              'unlimited memlock limit; not tried otherwise)'),
        _spec('cpu_latency_us', latency, 'us',
              'while it runs, no CPU may take longer than this to wake (PM QoS, '
              '/dev/cpu_dma_latency; needs root): 0 keeps idle CPUs out of sleep states, '
              'on a VM out of halting; -1 asks nothing', -1, 1_000_000),
    )


#: A managed node's start (plant_emulator, can_bridge: rbla_ros.nodes.managed).
AUTOSTART = _spec('autostart', True, '-', 'walk the lifecycle transitions configure and '
                  'activate at start; false: stay unconfigured until ~/change_state asks')

#: The plant's loop, for both models.
PLANT_LOOP = (
    AUTOSTART,
    _spec('timing', 'wall', '-',
          "'wall': real-time thread on absolute deadlines; 'lockstep': publish /clock and "
          "step once the controller answered; 'follow': step on the node clock (/clock)"),
    _spec('rate_hz', 1000.0, 'Hz', 'model step rate', 1.0, 20000.0),
    _spec('publish_rate_hz', 200.0, 'Hz', 'sensor rate: joint_states (wall, follow) and the '
          "wall loop's wake-up rate; must divide rate_hz (docs/timing.md derives 200 Hz)",
          1.0, 20000.0),
    _spec('demand_rate_hz', 100.0, 'Hz', 'demand rate (wall, follow); must divide rate_hz',
          1.0, 20000.0),
    _spec('lockstep_timeout_s', 1.0, 's',
          'lockstep: wall time to wait for an answer before re-sending the state', 0.01, 60.0),
    _spec('start_subscribers', 1, '-',
          'joint_states subscribers to wait for before the first step (the controller, plus '
          "any monitor or logger that must see t = 0; a live view's readers come on top); "
          'lockstep always, wall and follow with wait_for_controller', 1, 1000),
    _spec('max_catchup_steps', 100, '-',
          'most model steps run in one tick to catch up with the clock', 1, 100000),
    _spec('spin_margin_us', 100.0, 'us',
          'wall: the longest spin on the clock before each deadline instead of sleeping; the '
          'loop learns from its wake-ups how much of it the host needs (the 99th percentile '
          'of its oversleep + 5 us; costs about that x rate of one core); 0: never spin',
          0.0, 1e5),
    *_realtime('plant', 80, lock=True, how="SCHED_FIFO for the rig's own process in wall time "
               '(a thread of the node with a virtual CAN bus) and SCHED_RR one below for the '
               'node'),
    _spec('can_interface', '', '-', "wall: put the rig's frames on this python-can interface "
          "itself, as the rig's firmware would (socketcan, udp_multicast, virtual); '' "
          'publishes joint_states and demand on ROS instead'),
    _spec('rig_in_process', False, '-', "wall: run the rig's loop in a thread of this node "
          'instead of a process of its own (the layout before 2026-12-18, kept for comparison; '
          'always so with can_interface virtual)'),
    _spec('can_channel', 'vcan0', '-', 'python-can channel with can_interface'),
    _spec('can_bitrate', 0, 'bit/s', 'bitrate to ask for with can_interface (0: as set up)',
          0, 8_000_000),
    _spec('dbc_file', '', '-', "the DBC with can_interface; '' for the installed "
          "config/rbla_rig.dbc (its GenMsgCycleTime sets each frame's cycle)"),
    _spec('can_rx_timeout_s', 0.05, 's', 'with can_interface: gear-command silence after which '
          'GearStatus reports a fault and the fail-safe idles the rig', 0.001, 60.0),
    _spec('can_failsafe', True, '-', 'with can_interface: the rig idles on its own when the '
          'controller falls silent, and refuses the brake gear near the stop (docs/can.md); '
          'false only to show what it prevents'),
    _spec('wait_for_controller', False, '-',
          'wall, follow: hold the plant at t=0 until the first derailleur/gear command '
          'arrives and start_subscribers joint_states readers are matched (lockstep always '
          'waits for its controller)'),
    COMMANDER,
    _spec('diagnostics_period_s', 1.0, 's', '/diagnostics period', 0.01, 60.0),
    _spec('fault_file', '', '-', "scenario or fault YAML whose faults and seed are injected "
          "(docs/faults.md); '' injects none.  With faults the plant also publishes "
          'rbla/truth and rbla/faults'),
    _spec('run_for_s', 0.0, 's', 'model time after which the run is finished (0: when the '
          'profile or cycle says)', 0.0, 1e7),
    _spec('exit_when_finished', False, '-', 'exit (status 0) once the run is finished and its '
          'last messages are acknowledged'),
)

#: Parameters only the mode controller declares.  Most may change at run time.
CONTROLLER_ONLY = (
    _spec('spring_angle_max_rad', 4.8, 'rad',
          'charge limit of the spring angle; within the strap (rig) or theta_smax (sedan)',
          1e-6, 1e4, read_only=False),
    _spec('spring_angle_empty_rad', 0.0, 'rad', 'spring angle counted as empty', 0.0, 1e4,
          read_only=False),
    _spec('charge_margin_rad', 0.05, 'rad',
          'extra margin below the limit, on top of the shift look-ahead', 0.0, 1e4,
          read_only=False),
    _spec('slip_margin_rad', 0.2, 'rad',
          'spring angle kept free for one unwanted shift into the brake gear at full charge '
          '(a slipping chain winds until the derailleur shifts back: shift_travel_rad x the '
          'brake spring rate, 0.196 rad on the rig)', 0.0, 1e4, read_only=False),
    _spec('refill_hysteresis_rad', 0.2, 'rad', 'drop below full before charging resumes',
          0.0, 1e4, read_only=False),
    _spec('empty_hysteresis_rad', 0.1, 'rad', 'rise above empty before launching resumes',
          0.0, 1e4, read_only=False),
    _spec('demand_enter', 0.5, 'demand units', '|demand| that starts RB or LA', 1e-9, 1e6,
          read_only=False),
    _spec('demand_exit', 0.2, 'demand units', '|demand| below which RB or LA ends', 0.0, 1e6,
          read_only=False),
    _spec('min_dwell_s', 0.1, 's', 'shortest stay in a mode for demand-driven changes',
          0.0, 60.0, read_only=False),
    _spec('min_brake_speed_rad_s', 0.5, 'rad/s', 'slowest forward axle speed for RB',
          0.0, 1e4, read_only=False),
    _spec('stale_timeout_s', 0.015, 's',
          'joint_states silence after which the derailleur goes to idle', 1e-4, 10.0,
          read_only=False),
    _spec('recovery_s', 0.25, 's', 'after an interlock (stale, non-finite or faulted input, '
          'overrun), stay idle until none has fired for this long (a shift: 0.25 s at 2 rev/s)',
          0.0, 60.0, read_only=False),
    _spec('limit_to_demand', False, '-',
          'sedan: idle when the spring would brake or launch harder than the demand (§5)',
          read_only=False),
    _spec('lockstep', False, '-',
          'answer every joint_states on rbla/step_ack, pairing it with its demand; decide on '
          "the sample stamp (use with the plant's timing: lockstep)"),
    _spec('supervision', True, '-', 'check every sample for sensor, spring and derailleur '
          'faults and idle on one (docs/faults.md); false only to show what the checks catch'),
    _spec('torque_tolerance_nm', 0.5, 'N·m', 'spring torque against angle: allowed mismatch, '
          'plus 3 % of the expected torque', 0.0, 1e6),
    _spec('kinematic_tolerance_rad', 0.05, 'rad', 'spring angle against integrated axle speed '
          'over 0.1 s: allowed mismatch, plus 10 % of the predicted change', 0.0, 1e4),
    _spec('agreement_threshold_rad', 0.01, 'rad', 'sensor disagreement: the CUSUM of the '
          'spring angle against the integrated axle speed (50 ms windows, 10 % drift) that '
          'idles and latches (a 20 % bias or scale error within 0.5 s; docs/faults.md)',
          1e-6, 10.0),
    _spec('agreement_drift', 0.1, '-', "sensor disagreement: the part of each window's "
          'motion that is not evidence (half the smallest error to find)', 0.0, 1.0),
    _spec('engage_timeout_s', 0.5, 's', 'a commanded gear not engaged after this long (and '
          'twice shift_travel_rad of axle rotation) is a derailleur fault', 0.001, 60.0),
    _spec('fault_confirm_s', 0.02, 's', 'a finding must persist this long to count as a fault',
          0.0, 10.0),
    _spec('fault_hold_s', 1.0, 's', 'a detected fault holds idle this long after it was last '
          'seen', 0.0, 3600.0),
    *_realtime('controller', 60, lock=True, how='SCHED_FIFO for its executor thread and '
               'SCHED_RR one below for the rest of the process'),
    _spec('diagnostics_period_s', 1.0, 's', '/diagnostics period', 0.01, 60.0),
)

#: mcap_logger: what to record and how the bag is cut.
LOGGER_PARAMS = (
    _spec('output', '', '-', 'bag directory to create (never overwritten); empty: '
          'rbla_YYYY_MM_DD-HH_MM_SS in the working directory, as rosbag2 names its bags'),
    _spec('topics', [], '-', 'topics to record (absolute or relative names); empty and no '
          'regex: every topic'),
    _spec('regex', '', '-', 'also record the topics this regular expression matches (re.search)'),
    _spec('exclude_regex', '', '-', 'never record the topics this regular expression matches'),
    _spec('include_hidden_topics', False, '-', 'also record hidden topics (a part starting '
          'with _)'),
    _spec('start_publishers', [], '-', "entries 'topic=N': subscribe to no other topic until "
          "the recording of each of these topics is matched to N publishers besides the "
          "logger's own, so a node that starts on its readers (the plant) waits until the "
          "logger hears the graph"),
    _spec('discovery_period_s', 0.1, 's', 'how often the graph is searched for new topics',
          0.01, 60.0),
    _spec('queue_depth', 1000, 'messages', 'subscription history depth (keep last)', 1, 1000000),
    _spec('chunk_size_bytes', 262144, 'B', 'uncompressed size at which an MCAP chunk is closed',
          1024, 1 << 30),
    _spec('flush_period_s', 1.0, 's', 'the open chunk is closed and written at least this '
          'often: what a SIGKILL can lose', 0.01, 3600.0),
    _spec('max_bag_size_bytes', 0, 'B', 'start NAME_<i+1>.mcap once a file is this big (0: '
          'never)', 0, 1 << 50),
    _spec('max_bag_duration_s', 0.0, 's', 'start the next file after this much log time (0: '
          'never)', 0.0, 1e9),
    _spec('drain_period_s', 0.05, 's', 'take what arrived every this often instead of waking '
          'for each message (log times are the reception times either way; 0: each message '
          'as it comes)', 0.0, 10.0),
    _spec('snapshot_mode', False, '-', 'keep a bounded ring of recent messages instead of '
          'writing each one; ~/snapshot (std_srvs/Trigger) writes the last snapshot_before_s '
          'and the next snapshot_after_s to output/snapshot_NNN'),
    _spec('snapshot_before_s', 10.0, 's', 'snapshot_mode: seconds kept before a trigger',
          0.0, 3600.0),
    _spec('snapshot_after_s', 5.0, 's', 'snapshot_mode: seconds written after a trigger',
          0.0, 3600.0),
    _spec('snapshot_max_bytes', 64 << 20, 'B', 'snapshot_mode: most the ring holds (payloads '
          'plus 120 B each); the oldest go first', 1024, 1 << 40),
    _spec('snapshot_on_error', True, '-', 'snapshot_mode: trigger by itself when a '
          '/diagnostics status turns ERROR'),
    *_realtime('logger', 50, lock=False, latency=-1),
    _spec('diagnostics_period_s', 1.0, 's', '/diagnostics period', 0.01, 60.0),
)

#: bag_replay: what to play, how fast, and the regression check.
REPLAY_PARAMS = (
    _spec('bag', '', '-', 'the bag to play: a rosbag2 directory or an .mcap file (required)'),
    _spec('mode', 'play', '-', "'play' publishes the bag; 'regression' feeds its plant topics to "
          'a live mode_controller and compares the gears'),
    _spec('rate', 1.0, '-', 'playback speed factor', 1e-3, 1e3),
    _spec('start_offset_s', 0.0, 's', 'skip this much of the bag from its first message',
          0.0, 1e9),
    _spec('loop', False, '-', 'play again from the start at the end (play mode)'),
    _spec('topics', [], '-', 'play only these topics (empty: all)'),
    _spec('clock', False, '-', 'publish /clock in the bag time (play mode; regression always '
          'does)'),
    _spec('clock_rate_hz', 100.0, 'Hz', '/clock rate between messages', 1.0, 1e4),
    _spec('start_delay_s', 0.5, 's', 'time given to discovery before the first message',
          0.0, 60.0),
    _spec('wait_for_subscribers', 0, '-', 'play mode: first wait until each played topic has '
          'this many matched readers (at most 60 s); start_delay_s then gives their side of the '
          'match time to complete', 0, 1000),
    _spec('regression_tolerance_s', 0.05, 's', 'wall-time bags: how far a gear change may move '
          'before it is a difference', 0.0, 60.0),
    _spec('answer_timeout_s', 5.0, 's', 'lock-step bags: how long to wait for each answer',
          0.01, 600.0),
    _spec('report_file', '', '-', "regression: also write every recorded and replayed gear "
          "decision to this CSV (source,t_s,gear); '' for none"),
)

#: can_bridge: the bus, the DBC, which side, and the timing of the frames.
CAN_BRIDGE_PARAMS = (
    AUTOSTART,
    IDLE_GEAR,
    _spec('interface', 'socketcan', '-', "python-can interface: 'socketcan' (vcan0, can0), "
          "'virtual', 'udp_multicast', or any other python-can interface"),
    _spec('channel', 'vcan0', '-', 'python-can channel (vcan0, can0, a multicast group ...)'),
    _spec('bitrate', 0, 'bit/s', 'bus bitrate to ask for (0: as the interface is set up; '
          'SocketCAN takes it from ip link)', 0, 8_000_000),
    _spec('dbc_file', '', '-', "the DBC; '' for the installed config/rbla_rig.dbc"),
    _spec('side', 'controller', '-', "'controller': frames -> joint_states and engaged, gear "
          "-> frames; 'rig': the mirror image, in place of the rig's microcontroller"),
    _spec('tx_period_s', 0.01, 's', 'period of the cyclic gear-command / gear-status frames',
          0.001, 10.0),
    _spec('rx_timeout_s', 0.05, 's', 'silence after which nothing is published and '
          '/diagnostics goes to ERROR', 0.001, 60.0),
    _spec('counter_tolerance', 1, '-', 'largest accepted E2E counter step (1: no frame may be '
          'lost)', 1, 15),
    _spec('reconnect_min_s', 0.1, 's', 'first wait before reopening a failed bus', 0.01, 60.0),
    _spec('reconnect_max_s', 5.0, 's', 'longest wait between reopening attempts', 0.01, 600.0),
    _spec('raw_log', '', '-', "also log every frame to this file through python-can ('.log' "
          "candump, '.blf'); '' for none"),
    _spec('heartbeat_period_s', 0.1, 's', "period of this side's heartbeat frame", 0.01, 10.0),
    _spec('kernel_filters', True, '-', 'on socketcan, filter to the DBC IDs in the kernel (then '
          'unknown IDs are not seen, so not counted); false: filter and count in the bridge'),
    _spec('start_subscribers', 1, '-', 'controller side: send no gear command (so the rig '
          'does not start) before this many joint_states readers are matched (a live '
          "view's come on top)", 1, 1000),
    COMMANDER,
    *_realtime('bridge', 70, lock=True, how='SCHED_FIFO for its receive thread and SCHED_RR '
               'one below for the rest of the process'),
    _spec('diagnostics_period_s', 1.0, 's', '/diagnostics period', 0.01, 60.0),
)

#: live_view: the Foxglove WebSocket server and what it relays (rbla_ros.apps.live_view).
LIVE_VIEW_PARAMS = (
    _spec('host', '127.0.0.1', '-', 'address the Foxglove WebSocket server listens on (a '
          'non-loopback one only with allow_remote)'),
    _spec('port', 8765, '-', 'its TCP port (0: any free one, logged)', 0, 65535),
    _spec('allow_remote', False, '-', 'allow a host that is not a loopback address'),
    _spec('topics', ['joint_states', 'rbla/truth', 'rbla/faults', 'derailleur/gear',
                     'derailleur/engaged', 'rbla/mode', 'demand', '/diagnostics', '/clock'], '-',
          'topics offered to clients, once published; each is subscribed only while a client '
          'shows it'),
    _spec('client_queue', 1024, '-', "messages each client's outbox holds before the oldest "
          'is dropped (reported on /diagnostics)', 1, 1_000_000),
    _spec('discovery_period_s', 0.5, 's', 'how often new topics are looked for', 0.05, 60.0),
    _spec('diagnostics_period_s', 1.0, 's', '/diagnostics period', 0.01, 60.0),
)

MODELS = ('rig', 'sedan')


def plant_specs(model: str) -> tuple[ParamSpec, ...]:
    """Every parameter the plant emulator declares for ``model``.

    Raises:
        ConfigError: naming ``model`` if it is unknown.

    """
    _check_model(model)
    body = RIG_STORE + RIG_PLANT if model == 'rig' else SEDAN_HARDWARE + SEDAN_ROAD
    return (MODEL,) + GEARING + SHARED_LOOP + body + PLANT_LOOP


def controller_specs(model: str) -> tuple[ParamSpec, ...]:
    """Every parameter the mode controller declares for ``model``.

    Raises:
        ConfigError: naming ``model`` if it is unknown.

    """
    _check_model(model)
    return (MODEL,) + GEARING + SHARED_LOOP + (RIG_STORE if model == 'rig' else SEDAN_HARDWARE) \
        + CONTROLLER_ONLY


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise ConfigError('model', f'{model!r} is not one of {", ".join(MODELS)}')


#: The rig's parameter sets (the defaults above are the rig's).
PLANT_PARAMS = plant_specs('rig')
CONTROLLER_PARAMS = controller_specs('rig')


def build_transmission(v: Mapping[str, ParamValue]) -> Transmission:
    """Transmission from parameter values.

    Raises:
        ConfigError: naming the offending parameter.

    """
    return Transmission(
        ratio_a=_float(v, 'ratio_a'),
        sprocket_ratios=tuple(float(x) for x in _list(v, 'sprocket_ratios')),
        spring_ratio=_float(v, 'spring_ratio'),
        wind_direction=_int(v, 'wind_direction'),
        brake_gear=_int(v, 'brake_gear'),
        idle_gear=_int(v, 'idle_gear'),
        launch_gear=_int(v, 'launch_gear'),
    )


def build_spring(v: Mapping[str, ParamValue]) -> StrapSpring:
    """The rig's strap spring from parameter values.

    Raises:
        ConfigError: naming the offending parameter.

    """
    return StrapSpring(stiffness_n_per_m=_float(v, 'spring_stiffness_n_per_mm') * 1000.0,
                       spool_radius_m=_float(v, 'spool_radius_m'),
                       strap_length_m=_float(v, 'strap_length_m'))


def build_torsion_spring(v: Mapping[str, ParamValue]) -> TorsionSpring:
    """The sedan's torsion spring from its geometry, Eq. (16), with the §5 constraints.

    Raises:
        ConfigError: naming the parameter, if the spring index C = D_s / d_s is outside
            [4, 12] or the stress of Eq. (17) at theta_smax exceeds the limit.

    """
    d = _float(v, 'spring_wire_diameter_m')
    coil = _float(v, 'spring_coil_diameter_m')
    limit = _float(v, 'spring_angle_limit_rad')
    c = design.spring_index(d, coil)
    if not 4.0 <= c <= 12.0:
        raise ConfigError('spring_coil_diameter_m', f'spring index C = D_s / d_s = {c:.3g} is '
                          'outside [4, 12] (§5)')
    k = design.torsion_spring_stiffness(d, coil, _float(v, 'spring_active_coils'),
                                        _float(v, 'spring_modulus_pa'))
    sigma = design.bending_stress(k, limit, d, c)
    if sigma > _float(v, 'spring_stress_limit_pa'):
        raise ConfigError('spring_angle_limit_rad', f'{limit} rad stresses the wire to '
                          f'{sigma / 1e6:.0f} MPa, over spring_stress_limit_pa = '
                          f'{_float(v, "spring_stress_limit_pa") / 1e6:.0f} MPa (Eq. 17)')
    return TorsionSpring(k, limit)


def build_vehicle(v: Mapping[str, ParamValue], *, cycle: DriveCycle | None = None,
                  with_cycle: bool = True) -> VehicleConfig:
    """VehicleConfig from parameter values; J per gear from Eq. (32), kinetic-energy form.

    Args:
        v: parameter values (the road-load ones are optional: the controller has none).
        cycle: the drive cycle; None reads ``cycle_file`` (the packaged UDDS if empty).
        with_cycle: False builds the vehicle without any cycle (the controller's case).

    Raises:
        ConfigError: naming the offending parameter.

    """
    trans = build_transmission(v)
    inertia = design.InertiaInputs(
        j_w=_float(v, 'wheel_inertia_kg_m2'), j_d=_float(v, 'carrier_inertia_kg_m2'),
        d_a1=_float(v, 'gear_a1_diameter_m'), d_b1=_float(v, 'gear_b1_diameter_m'),
        d_s1=_float(v, 'gear_s1_diameter_m'), width=_float(v, 'gear_width_m'),
        density=_float(v, 'steel_density_kg_m3'))
    j = tuple(design.effective_inertia_kinetic(inertia, trans.ratio_a, rb, trans.spring_ratio)
              for rb in trans.sprocket_ratios)
    drag = (_float(v, 'drag_coefficient') * _float(v, 'frontal_area_m2')
            if bool(v.get('drag_enabled', False)) else 0.0)
    if cycle is None and with_cycle:
        cycle = load_cycle(str(v.get('cycle_file', '')))
    # The road-load values are the plant's alone; without them VehicleConfig's defaults hold.
    road = {field: _float(v, name) for field, name in (('air_density', 'air_density_kg_m3'),
                                                      ('grade_rad', 'grade_rad')) if name in v}
    return VehicleConfig(
        transmission=trans, spring=build_torsion_spring(v),
        mass_kg=_float(v, 'vehicle_mass_kg'), wheel_radius_m=_float(v, 'wheel_radius_m'),
        inertia_by_gear=j, cycle=cycle, drag_area_cd=drag,
        shift_travel_rad=_float(v, 'shift_travel_rad'), shift_time_s=_float(v, 'shift_time_s'),
        **road)


def build_rig(v: Mapping[str, ParamValue]) -> RigConfig:
    """RigConfig from parameter values.

    Raises:
        ConfigError: naming the offending parameter.

    """
    return RigConfig(transmission=build_transmission(v), spring=build_spring(v),
                     drag_torque_nm=_float(v, 'drag_torque_nm'),
                     inertia_kg_m2=_float(v, 'inertia_kg_m2'),
                     shift_travel_rad=_float(v, 'shift_travel_rad'),
                     shift_time_s=_float(v, 'shift_time_s'),
                     operator_max_accel_rad_s2=_float(v, 'operator_max_accel_rad_s2'))


def build_profile(v: Mapping[str, ParamValue]) -> OperatorProfile:
    """The scripted operator from the ``profile.*`` parameters.

    Raises:
        ProfileError: naming the offending parameter.

    """
    return OperatorProfile.from_lists(
        names=[str(x) for x in _list(v, 'profile.phase_names')],
        drives=[str(x) for x in _list(v, 'profile.drive')],
        values=[float(x) for x in _list(v, 'profile.value')],
        demands=[float(x) for x in _list(v, 'profile.demand')],
        durations=[float(x) for x in _list(v, 'profile.duration_s')],
        loop=bool(v['profile.loop']))


def build_policy(v: Mapping[str, ParamValue]) -> PolicyConfig:
    """PolicyConfig from the controller's parameter values.

    The charge look-ahead is the spring angle the brake gear still winds while a shift to idle
    completes: ``spring_rate(brake_gear) * (shift_travel_rad + shift_time_s * |axle speed|)``,
    plus ``charge_margin_rad`` and ``slip_margin_rad``; in lockstep ``control_period_s`` adds
    to ``shift_time_s``.  The discharge look-ahead is the same for the launch gear.

    Raises:
        ConfigError: naming the offending parameter, including a charge limit beyond the strap.

    """
    trans = build_transmission(v)
    limit = _float(v, 'spring_angle_max_rad')
    if v.get('model', 'rig') == 'rig':
        hard, what = build_spring(v).wound_limit_rad, 'the strap limit strap_length_m / ' \
            'spool_radius_m'
        if bool(v.get('limit_to_demand', False)):
            raise ConfigError('limit_to_demand', 'needs the sedan model (the rig controller '
                              'does not know the rig inertia)')
    else:
        hard, what = _float(v, 'spring_angle_limit_rad'), 'spring_angle_limit_rad'
    if limit > hard:
        raise ConfigError('spring_angle_max_rad', f'{limit} rad is past {what} = {hard:.4g} rad')
    travel = _float(v, 'shift_travel_rad')
    # In lockstep the controller acts once per control period, so that much more may pass.
    shift_time = _float(v, 'shift_time_s') + (
        _float(v, 'control_period_s') if bool(v.get('lockstep', False)) else 0.0)
    margin = _float(v, 'charge_margin_rad') + _float(v, 'slip_margin_rad')
    brake_rate = trans.spring_rate(trans.brake_gear)
    launch_rate = -trans.spring_rate(trans.launch_gear)
    return PolicyConfig(
        spring_angle_max_rad=limit,
        spring_angle_empty_rad=_float(v, 'spring_angle_empty_rad'),
        charge_lookahead_rad=travel * brake_rate + margin,
        discharge_lookahead_rad=travel * launch_rate,
        charge_lookahead_s=shift_time * brake_rate,
        discharge_lookahead_s=shift_time * launch_rate,
        refill_hysteresis_rad=_float(v, 'refill_hysteresis_rad'),
        empty_hysteresis_rad=_float(v, 'empty_hysteresis_rad'),
        demand_enter=_float(v, 'demand_enter'),
        demand_exit=_float(v, 'demand_exit'),
        min_dwell_s=_float(v, 'min_dwell_s'),
        min_brake_speed_rad_s=_float(v, 'min_brake_speed_rad_s'),
        stale_timeout_s=_float(v, 'stale_timeout_s'),
        recovery_s=_float(v, 'recovery_s'),
    )


def build_supervision(v: Mapping[str, ParamValue]) -> tuple[SupervisionConfig,
                                                             Callable[[float], float]]:
    """The supervision thresholds, and the spring's torque at an angle, from parameter values.

    Raises:
        ConfigError: naming the offending parameter.

    """
    trans = build_transmission(v)
    spring: StrapSpring | TorsionSpring = (build_spring(v) if v.get('model', 'rig') == 'rig'
                                           else build_torsion_spring(v))
    config = SupervisionConfig(
        spring_rates=trans.spring_rates,
        torque_tolerance_nm=_float(v, 'torque_tolerance_nm'),
        kinematic_tolerance_rad=_float(v, 'kinematic_tolerance_rad'),
        agreement_threshold_rad=_float(v, 'agreement_threshold_rad'),
        agreement_drift=_float(v, 'agreement_drift'),
        engage_timeout_s=_float(v, 'engage_timeout_s'),
        engage_travel_rad=2.0 * _float(v, 'shift_travel_rad'),
        confirm_s=_float(v, 'fault_confirm_s'),
        hold_s=_float(v, 'fault_hold_s'),
        enabled=bool(v['supervision']))
    return config, spring.torque


def defaults(specs: tuple[ParamSpec, ...]) -> dict[str, ParamValue]:
    """The default value of each parameter in ``specs``."""
    return {s.name: s.default for s in specs}


def _float(v: Mapping[str, ParamValue], name: str) -> float:
    value = v[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(name, f'must be a number, got {value!r}')
    return float(value)


def _int(v: Mapping[str, ParamValue], name: str) -> int:
    value = v[name]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(name, f'must be an integer, got {value!r}')
    return value


def _list(v: Mapping[str, ParamValue], name: str) -> list[float] | list[int] | list[str]:
    value = v[name]
    if not isinstance(value, list):
        raise ConfigError(name, f'must be a list, got {value!r}')
    return value


def load_params_file(path: str, node_name: str,
                     specs: tuple[ParamSpec, ...]) -> dict[str, ParamValue]:
    """The values a node named ``node_name`` gets from a ROS 2 params file, over the defaults.

    Sections apply as rcl applies them: ``/**`` first, then the node's own name (with or
    without a leading slash).

    Raises:
        ConfigError: if the file cannot be read, or the node's own section names a parameter
            that ``specs`` lacks (``/**`` may hold other nodes' parameters and is not checked).

    """
    import yaml  # only this helper needs it

    try:
        with open(path, encoding='utf-8') as handle:
            doc = yaml.safe_load(handle) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError('params_file', f'cannot read {path}: {err}') from err
    known = {s.name for s in specs}
    values = defaults(specs)
    for section in ('/**', node_name, '/' + node_name):
        if not isinstance(doc.get(section) or {}, Mapping):
            raise ConfigError('params_file', f'section {section!r} of {path} is not a mapping')
        params = (doc.get(section) or {}).get('ros__parameters') or {}
        for name, value in _flatten(params).items():
            if name in known:
                values[name] = value
            elif section != '/**':
                raise ConfigError(name, f'is not a parameter of {node_name} (in {path})')
    return values


def _flatten(tree: Mapping[str, object], prefix: str = '') -> dict[str, ParamValue]:
    out: dict[str, ParamValue] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value  # type: ignore[assignment]
    return out
