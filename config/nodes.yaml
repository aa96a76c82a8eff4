# Settings of each node (not physics: that is config/axis.yaml). ROS 2 parameter-file format.
# Every node reads both files by default; `--ros-args --params-file FILE` or `-p name:=value`
# override single values.
plant_node:
  ros__parameters:
    rate_hz: 1000.0              # sample rate, Hz
    clock_mode: realtime         # realtime | lockstep
    command_timeout: 0.005       # s: a command older than this sets the valve to 0 V; realtime: a
                                 # command arriving this long after its sample is dropped (stale_commands)
    duration: 0.0                # s of (simulated) time to run, 0 = until stopped
    diagnostics_period: 0.5      # s (wall clock) between /diagnostics messages
    lockstep_timeout: 10.0       # s (wall clock) to wait for the command answering a sample
    lockstep_resend_period: 0.1  # s (wall clock) between re-sends of an unanswered sample
    lockstep_subscribers: 1      # lockstep: start when this many nodes subscribe to each sample topic
                                 # (and, if > 0, a node publishes valve/command)
    realtime_loop: deadline      # deadline: sleep to absolute deadlines + short final spin | timer: rclpy timer
    deadline_spin_margin: 1.0e-4 # s before each deadline when the loop stops serving callbacks
    deadline_busy_wait: 2.0e-5   # s of that margin polled; before it the loop sleeps (time.sleep)
    publish_applied: false       # also publish valve/applied: the voltage held over the period before each sample
    noise_seed: 0                # seed of the sensor noise (sensor.* in config/axis.yaml; off by default)

driver_node:
  ros__parameters:
    # The hardware path (docs/hardware.md). Defaults talk to device_emulator on loopback;
    # a rig's addresses and its sensors' calibration are yours to set.
    local_address: 127.0.0.1     # this computer's address on the rig network (bound)
    local_port: 47301            # UDP port the device sends its sensor frames to
    device_address: 127.0.0.1    # the I/O board
    device_port: 47300           # UDP port the I/O board listens on (and sends from)
    calibration:                 # value = offset + scale * counts
      position_scale: 1.0e-6     # m per count (1 um linear encoder)
      position_offset: 0.0       # m at 0 counts
      pressure_1_scale: 20.0     # Pa per count
      pressure_1_offset: 0.0     # Pa absolute at 0 counts (gauge sensor: the ambient pressure)
      pressure_2_scale: 20.0     # Pa per count
      pressure_2_offset: 0.0     # Pa absolute at 0 counts
    position_range_margin: 0.005 # m beyond [0, model.stroke] a position reading is still valid
    pressure_range_min: 2.0e4    # Pa absolute: pressure readings outside [min, max] are faults
    pressure_range_max: 1.0e6    # Pa absolute
    velocity_range_max: 5.0      # m/s: a measured |velocity| above this is a fault
    soft_limit_margin: 0.01      # m from each end stop: commands further into the stop -> 0 V
    valve_voltage_limit: 0.0     # V, largest |command| forwarded; 0 = valve.voltage_max
    velocity_filter_cutoff: 50.0 # Hz, velocity estimate when the device sends none
    command_timeout: 0.005       # s without a command (or a command this late) -> 0 V
    stale_timeout: 0.02          # s without a valid sensor frame -> 0 V, output off, latched
    safe_frame_period: 0.01      # s between 0 V frames while the sensor stream is stale
    diagnostics_period: 0.5      # s between /diagnostics messages
    # A managed (lifecycle) node: it starts unconfigured and drives nothing; configure opens
    # the socket and waits for the board, activate enables the valve (docs/hardware.md).
    configure_timeout: 5.0       # s configure waits for the first valid sensor frame
    autostart: false             # true: configure + activate at start (simulated path only;
                                 # keep false on a rig)

device_emulator:
  ros__parameters:
    # The simulated axis behind the rig protocol (a plain process, no ROS).
    local_address: 127.0.0.1     # address the emulated I/O board listens on
    local_port: 47300
    host_address: 127.0.0.1      # where sensor frames go (driver_node's local address/port)
    host_port: 47301
    rate_hz: 1000.0              # sensor frames per second
    watchdog_timeout: 0.02       # s without a valid command -> valve 0 V, WATCHDOG_TRIPPED
    send_velocity: true          # frames carry the velocity (false: the driver estimates it)
    seed: 0                      # of the sensor noise (sensor.position_noise, sensor.pressure_noise
                                 # in config/axis.yaml)
    duration: 0.0                # s of model time, 0 = until stopped
    status_period: 0.0           # s between status lines on stdout, 0 = none
    calibration:                 # the emulated sensors: counts = (value - offset) / scale
      position_scale: 1.0e-6
      position_offset: 0.0
      pressure_1_scale: 20.0
      pressure_1_offset: 0.0
      pressure_2_scale: 20.0
      pressure_2_offset: 0.0

reference_node:
  ros__parameters:
    profile: sine                # sine | hold | steps | multisine
    sine_amplitude: 0.15         # m (paper)
    sine_frequency: 1.0          # Hz (paper)
    sine_bias: 0.25              # m (paper)
    hold_position: 0.25          # m
    step_positions: [0.25, 0.35, 0.15, 0.25]  # m, targets in order
    step_dwell: 1.0              # s spent at each target, including the blend
    step_blend: 0.3              # s of septic (7th-order) blend between targets
    multisine_frequencies: [0.1, 0.2, 0.3, 0.5, 0.8, 1.3]  # Hz, each a multiple of 1 mHz, Schroeder
                                 # phases (config/excitation.yaml: the identification's)
    multisine_amplitude: 0.2     # m: y spans bias +/- amplitude exactly
    multisine_bias: 0.3          # m
    sample_period: 0.001         # s between trajectory points
    horizon: 0.1                 # s of trajectory in each message (0.2 s cost the controller
                                 # twice the decoding: docs/performance.md)
    publish_period: 0.05         # s between messages (simulated time in lockstep)

pid_node:
  ros__parameters:
    # Eq. (8) with the paper's gains. gains_unit: conductance means p, i, d are the paper's
    # numbers (u in m^3/(s Pa) per metre of error); the node converts them to volts through
    # valve.conductance_max, as the plant converts volts back (docs/controllers.md).
    gains_unit: conductance      # conductance | volt
    p: 2.5e-6                    # Kp: conductance per m (-> 250 V/m), or V/m with gains_unit: volt
    i: 1.8e-7                    # Ki: per (m s) (-> 18 V/(m s))
    d: 2.5e-7                    # Kd: s per m (-> 25 V s/m)
    i_clamp_min: 0.0             # V, bounds of the I term; both 0: no integral clamp (paper)
    i_clamp_max: 0.0             # V
    u_clamp_min: -10.0           # V
    u_clamp_max: 10.0            # V
    antiwindup_strategy: none    # none | back_calculation | conditional_integration
    tracking_time_constant: 0.0  # s, back_calculation; 0 = sqrt(Ti*Td) or Ti
    derivative_on_measurement: false  # true: D acts on -y only (no kick from the reference)
    derivative_filter_time_constant: 0.0  # s, first-order filter of the D term, 0 = none
    error_deadband: 0.0          # m

fl_node:
  ros__parameters:
    # Eqs. (9)-(16). Gains from the poles (paper: -6, -100, -100 -> 206, 11200, 60000), or
    # set k_a, k_v, k_y directly (all three non-zero) to override the poles.
    poles: [-6.0, -100.0, -100.0]
    k_a: 0.0
    k_v: 0.0
    k_y: 0.0
    beta_min_fraction: 0.01      # beta is kept >= this fraction of beta at mid-stroke, mid-pressure
    u_clamp_min: -10.0           # V
    u_clamp_max: 10.0            # V

smc_node:
  ros__parameters:
    # Eqs. (17)-(22), the paper's tuning; n0, d1, d2 are the nominal model of its ref. [2].
    lambda: 150.0                # 1/s
    k_s: 25.0                    # V, switching gain
    phi: 4.0                     # m/s^2, boundary layer width of S
    n0: 926.8                    # m/(s^3 V)
    d1: 405.8                    # 1/s^2
    d2: 17.27                    # 1/s
    nominal_model: gains         # gains: n0, d1, d2 above | axis: from the axis model, linearised
                                 # at mid-stroke (an identified rig's model reaches u_eq too)
    u_clamp_min: -10.0           # V
    u_clamp_max: 10.0            # V

controller_node:
  ros__parameters:
    # The generic controller node: `law` (read-only) picks a law of the entry-point group
    # pneumatic_controllers.laws (pid, fl, smc, or one another distribution installs). The
    # law's parameters are its own section, <law>_node above (docs/controllers.md).
    law: smc

# Settings every node has (the controller.* group only matters to controllers).
/**:
  ros__parameters:
    executor: events             # events (rclpy EventsExecutor) | single_threaded
    realtime_priority: 0         # > 0: SCHED_FIFO priority (needs permission; warns if refused)
    lock_memory: false           # true: mlockall (needs permission; warns if refused)
    cpu_affinity: -1             # >= 0: every thread of the node on this CPU (warns if refused); -1: any
    controller:
      stale_timeout: 0.05          # s (wall clock) without a state sample: publish 0 V once, wait
                                   # (realtime only: not with use_sim_time or a /clock publisher);
                                   # a gap this long between sample stamps resets the law's memory
      sync_timeout: 0.002          # s (wall clock): a sample whose parts are not all in by then is
                                   # skipped once a newer one arrives (realtime; lockstep only waits)
      velocity_source: measured    # measured | estimated (from position, for rigs without velocity)
      velocity_filter_cutoff: 50.0 # Hz, estimated velocity: first-order filtered difference
      diagnostics_decimation: 10   # publish internal terms every N-th sample
      lockstep_command_subscribers: 0  # lockstep: answer no sample before the command publisher has
                                   # matched this many subscriptions (compare: 2, plant + recorder)
      dither_amplitude: 0.0        # V, identification dither: +/- this added to the law's command,
                                   # then limited to valve.voltage_max; 0 = off (config/excitation.yaml)
      dither_hold: 0.02            # s each dither value is held (a pseudo-random sign per interval)
      dither_seed: 0               # seed of the dither sequence (a pure function of the sample stamp)

evaluator_node:
  ros__parameters:
    output: ""                   # bag directory; "" = runs/<date>_<time> (relative to the cwd)
    duration: 0.0                # s of sample time (state stamps) to record; 0 = until stopped
    compression: zstd            # zstd | lz4 | none
    chunk_size: 1048576          # bytes of uncompressed messages per chunk
    take_period: 0.01            # s (wall clock) between takes of the messages waiting in the recorded
                                 # topics' histories (10 s deep at 1 kHz); read-only
    metrics_period: 0.5          # s (wall clock) between published metrics, at most...
    metrics_cpu_share: 0.02      # ...and evaluating the trial so far takes at most this share of a core
                                 # (the whole trial is evaluated each time: ~165 ms for 60 s at 1 kHz)
    steady_state_after: 1.0      # s from the first sample: max |e| after it is "steady" (1 Hz sine: one period)
    start_timeout: 30.0          # s (wall clock), realtime: wait from the start for a message of every other trial
                                 # stream before subscribing to state anyway (above Fast DDS's 20 s lease)
    end_timeout: 10.0            # s (wall clock) to wait, once duration is reached, for the other streams to catch up
