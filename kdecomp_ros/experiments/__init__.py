"""
The harness around the core: the fit/adapt experiments, motion models and the DH baseline.

Not part of the numerical library (kdecomp_ros/core/): these modules build test sets,
simulated arms, robot motion and deformations, train through core.recipes and score the
result; the CLI, reproduce and the benchmarks call them.
"""
