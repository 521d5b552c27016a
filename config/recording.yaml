# mcap_logger and bag_replay: every parameter at its default (rbla_ros/params/specs.py has the table).
#   mcap_logger --ros-args --params-file config/recording.yaml -p output:=run1
#   bag_replay  --ros-args --params-file config/recording.yaml -p bag:=run1
# `topics` is not listed: its default is an empty list, which rcl's YAML parser cannot read.
# Give it as a list, e.g.  topics: [joint_states, derailleur/gear]
mcap_logger:
  ros__parameters:
    output: ''                    # '' -> rbla_YYYY_MM_DD-HH_MM_SS in the working directory
    regex: ''                     # also record what this matches (Python re.search)
    exclude_regex: ''
    include_hidden_topics: false
    discovery_period_s: 0.1
    queue_depth: 1000
    chunk_size_bytes: 262144      # uncompressed bytes per zstd chunk
    flush_period_s: 1.0           # at most this much is lost to a SIGKILL
    max_bag_size_bytes: 0         # 0: one file
    max_bag_duration_s: 0.0       # 0: one file
    drain_period_s: 0.05          # batch the takes: one wake-up per 50 ms, not per message
    realtime_priority: 50         # SCHED_FIFO where allowed, below the controller
    cpu_affinity: ''
    lock_memory: false
    cpu_latency_us: -1            # -1: no PM QoS request (the logger need not wake fast)
    diagnostics_period_s: 1.0

bag_replay:
  ros__parameters:
    bag: ''                       # required: a bag directory or an .mcap file
    mode: play                    # play | regression
    rate: 1.0
    start_offset_s: 0.0
    loop: false
    clock: false
    clock_rate_hz: 100.0
    start_delay_s: 0.5
    wait_for_subscribers: 0
    regression_tolerance_s: 0.05
    answer_timeout_s: 5.0
    report_file: ''               # regression: every decision, recorded and replayed, as CSV
