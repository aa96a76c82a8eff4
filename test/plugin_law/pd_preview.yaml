# The law's section, given to compare with --params-file (or added to config/nodes.yaml).
pd_preview_node:
  ros__parameters:
    k_p: 250.0                 # V/m
    k_d: 25.0                  # V s/m
    preview_spacing: 0.001     # s: the reference one sample ahead
    u_clamp_min: -10.0         # V
    u_clamp_max: 10.0          # V
