# Sliding mode carrying the axis model (docs/controllers.md "Sliding mode", docs/identification.md):
# n0, d1, d2 of eq. (22) from the axis parameters (config/axis.yaml, or an identified rig's
# file) instead of the paper's numbers, and a switching gain that need only cover what that
# model leaves out. Read after the axis file:
#   ros2 run pneumatic_controllers smc_node --ros-args --params-file rig.yaml \
#       --params-file config/smc_axis_model.yaml
smc_node:
  ros__parameters:
    nominal_model: axis
    k_s: 5.0                     # V: with the model carried, 5 V keeps the valve out of
                                 # saturation (docs/identification.md, the three-way check)
