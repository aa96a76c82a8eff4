# The default robustness study (`make study`; docs/robustness.md). Format: pneumatic_eval.study.spec.
# The laws keep the nominal model of config/axis.yaml; the plant of each trial is drawn from the
# distributions below (ROS names of config/axis.yaml). Trial i is the same plant for every law.
laws: [pid, fl, smc]
trial:
  profile: sine                  # the paper's 1 Hz sine (reference_node's parameters, config/nodes.yaml)
  duration: 5.0                  # s: the paper's trial
trials_per_law: 300              # 0 failures of 300: success >= 99 % at 95 % confidence
seed: 20261215
law_model: both                  # nominal | true | both: the law keeps the nominal model, or gets the drawn one
distributions:
  model.mass: {uniform: [4.0, 10.0]}                       # kg (nominal 5.8)
  model.viscous_friction: {uniform: [0.7, 1.3], relative: true}   # +-30 % of 240 N s/m
  model.coulomb_friction: {uniform: [0.0, 40.0]}           # N (nominal 0)
  model.supply_pressure: {uniform: [5.0e5, 7.0e5]}         # Pa absolute (nominal 6e5)
  valve.conductance_max: {uniform: [0.8, 1.2], relative: true}    # +-20 % of C_max
  valve.dead_zone: {uniform: [0.0, 0.3]}                   # V
  valve.spool_time_constant: {uniform: [0.0, 0.01]}        # s
  valve.transport_delay_samples: {choice: [0, 1, 2]}       # periods
  sensor.position_noise: {choice: [2.0e-6]}                # m: the emulator's noise (docs/hardware.md)
  sensor.pressure_noise: {choice: [300.0]}                 # Pa
  sensor.position_resolution: {choice: [1.0e-6]}           # m: the emulator's counts (1 um, 20 Pa)
  sensor.pressure_resolution: {choice: [20.0]}             # Pa
