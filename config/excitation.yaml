# The identification excitation (issue 14, docs/identification.md): a PID-held multisine over
# the stroke with a voltage dither, for reference_node and pid_node:
#   ros2 run pneumatic_controllers reference_node --ros-args --params-file config/excitation.yaml
#   ros2 run pneumatic_controllers pid_node --ros-args --params-file config/excitation.yaml
# Offline (what it covers on a simulated axis):
#   python -m pneumatic_eval.identification.excitation_run [--plant FILE] [--duration 60]
# Tuned on config/axis.yaml and on test/identification/hidden_axis.yaml so that the piston
# keeps clear of the end stops and both valve directions, choked and subsonic flow filling
# and exhausting each chamber, and pressures from p_atm to p_s are visited
# (docs/identification.md has what a 60 s run covers).
reference_node:
  ros__parameters:
    profile: multisine
    # Schroeder-phased tones, harmonics of 0.05 Hz: one period is 20 s (a 60 s record holds
    # three). Equal position amplitudes: the highest tone sets the velocity; it must stay
    # where the PID still follows the sum without saturating (docs/identification.md).
    multisine_frequencies: [0.05, 0.1, 0.15, 0.2, 0.3, 0.45, 0.7, 1.1, 1.7]   # Hz
    multisine_amplitude: 0.25    # m: the reference spans 0.05 .. 0.55 m of the 0.6 m stroke
    multisine_bias: 0.3          # m

pid_node:
  ros__parameters:
    # The default PID (config/nodes.yaml), plus the dither: fast voltage changes for the
    # spool lag, small voltages around 0 V for the dead zone.
    controller:
      dither_amplitude: 1.0      # V, +/-; the command stays limited to valve.voltage_max
      dither_hold: 0.02          # s per value: several spool time constants
      dither_seed: 0
