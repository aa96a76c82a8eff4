# The one physical parameter set of the pneumatic axis, read by every node (plant, driver,
# controllers, evaluator) and every offline tool. ROS 2 parameter-file format: `/**` applies
# to any node name, so `--ros-args --params-file config/axis.yaml` works for each of them.
#
# Values marked (paper) are Weist & Arteaga, section II. Values marked (ours) are ones the
# paper leaves out; docs/model.md gives the reason for each.
/**:
  ros__parameters:
    model:
      piston_area_1: 4.9087e-4          # A1, m^2, chamber 1 (paper)
      piston_area_2: 4.9087e-4          # A2, m^2, chamber 2 (paper)
      mass: 5.8                          # M, kg, moving mass (paper)
      atmospheric_pressure: 1.0e5        # p_atm, Pa absolute (paper)
      viscous_friction: 240.0            # B, N s/m: F_FRVIS = B * x2 (paper)
      coulomb_friction: 0.0              # N, off by default (ours: the paper neglects it)
      stribeck_friction: 0.0             # N, breakaway force above Coulomb, off by default (ours)
      stribeck_velocity: 0.01            # m/s, Stribeck velocity (ours)
      friction_smoothing_velocity: 1.0e-3  # m/s, tanh width that smooths sign(x2) (ours)
      adiabatic_index: 1.4               # gamma (paper)
      dead_volume_1: 1.5e-5              # V10, m^3, incl. tubes (paper)
      dead_volume_2: 1.5e-5              # V20, m^3, incl. tubes (paper)
      stroke: 0.6                        # L, m (paper)
      gas_constant: 287.05               # R, J/(kg K) (paper)
      temperature: 293.15                # T, K (paper)
      air_density: 1.204                 # rho0, kg/m^3 at reference conditions (paper)
      supply_pressure: 6.0e5             # p_s, Pa absolute (ours: the paper gives none)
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
      conductance_max: 1.0e-7            # C_max, m^3/(s Pa): the paper's u at +voltage_max (ours)
      # The effects of a real axis (docs/model.md), each off by default (ours):
      dead_zone: 0.0                     # V, |V| <= dead_zone gives no flow; 0 = off
      spool_time_constant: 0.0           # s, first-order spool lag per period; 0 = off
      negative_conductance_ratio: 1.0    # C_max for V < 0 per C_max for V > 0; 1 = symmetric
      transport_delay_samples: 0         # periods before a command takes effect; 0 = off
    sensor:
      position_noise: 0.0                # m, std dev of the Gaussian noise on y; 0 = off
      pressure_noise: 0.0                # Pa, std dev of the noise on p1 and p2; 0 = off
      position_resolution: 0.0           # m, quantisation step of y; 0 = off
      pressure_resolution: 0.0           # Pa, quantisation step of p1 and p2; 0 = off
