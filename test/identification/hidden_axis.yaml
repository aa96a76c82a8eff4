# The hidden plant of issue 14's identification tests: an axis that differs from the
# nominal one (config/axis.yaml) in the parameters a rig differs in, with the sensor noise of
# a real axis. Same format as config/axis.yaml (every axis parameter, `/**` for any node), so
# device_emulator, plant_node and the offline tools take it with --params-file.
# Lines marked (hidden: nominal ...) differ from config/axis.yaml; every other value is the
# nominal one. The identification must recover the differing model and valve values.
/**:
  ros__parameters:
    model:
      piston_area_1: 4.9087e-4          # A1, m^2, chamber 1 (paper)
      piston_area_2: 4.9087e-4          # A2, m^2, chamber 2 (paper)
      mass: 7.5                          # M, kg, moving mass (hidden: nominal 5.8)
      atmospheric_pressure: 1.0e5        # p_atm, Pa absolute (paper)
      viscous_friction: 300.0            # B, N s/m (hidden: nominal 240)
      coulomb_friction: 20.0             # N (hidden: nominal 0)
      stribeck_friction: 0.0             # N, breakaway force above Coulomb, off by default (ours)
      stribeck_velocity: 0.01            # m/s, Stribeck velocity (ours)
      friction_smoothing_velocity: 1.0e-3  # m/s, tanh width that smooths sign(x2) (ours)
      adiabatic_index: 1.4               # gamma (paper)
      dead_volume_1: 1.8e-5              # V10, m^3 (hidden: nominal 1.5e-5)
      dead_volume_2: 2.2e-5              # V20, m^3 (hidden: nominal 1.5e-5)
      stroke: 0.6                        # L, m (paper)
      gas_constant: 287.05               # R, J/(kg K) (paper)
      temperature: 293.15                # T, K (paper)
      air_density: 1.204                 # rho0, kg/m^3 at reference conditions (paper)
      supply_pressure: 5.8e5             # p_s, Pa absolute (hidden: nominal 6.0e5)
      critical_pressure_ratio: 0.582     # b (paper)
      laminar_pressure_ratio: 0.999      # ratio above which the flow is linear (ours, ISO 6358 practice)
      end_stop_stiffness: 1.0e8          # N/m, contact stiffness at y = 0 and y = L (ours)
      end_stop_damping: 4.8e4            # N s/m, contact damping, about critical (ours)
      end_stop_damping_depth: 1.0e-5     # m, penetration over which the damping ramps in (ours)
      initial_position: 0.25             # m, home position (paper)
      initial_velocity: 0.0              # m/s (paper: at rest)
      initial_pressure_1: 3.5e5          # Pa absolute (ours: mid-way between p_atm and p_s)
      initial_pressure_2: 3.5e5          # Pa absolute (ours)
      leakage_conductance: 0.0           # k, kg/(s Pa): leak k (p1 - p2) from chamber 1 to 2; 0 = off (ours)
    valve:
      voltage_max: 10.0                  # V, command range is [-voltage_max, voltage_max] (ours)
      conductance_max: 0.8e-7            # C_max, m^3/(s Pa) for V > 0 (hidden: nominal 1.0e-7)
      # The effects of a real axis (docs/model.md), each off by default (ours):
      dead_zone: 0.3                     # V (hidden: nominal 0)
      spool_time_constant: 5.0e-3        # s (hidden: nominal 0)
      negative_conductance_ratio: 1.125  # 0.9e-7 for V < 0 (hidden: nominal 1)
      transport_delay_samples: 0         # periods before a command takes effect; 0 = off
    sensor:
      position_noise: 1.0e-5             # m (hidden: nominal 0)
      pressure_noise: 300.0              # Pa (hidden: nominal 0)
      position_resolution: 1.0e-6        # m (hidden: nominal 0)
      pressure_resolution: 50.0          # Pa (hidden: nominal 0)
