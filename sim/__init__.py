"""Physics and hardware stand-ins: the paper's model, its linear and nonlinear solutions, the plant.

`sim` imports nothing from `rig` or `analysis`.
"""
