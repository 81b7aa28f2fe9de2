"""
Reproduction of the paper's Section V: experiments as functions, plots and tables apart.

No rclpy here.  `runner.run_experiments` is what `kdecomp reproduce` calls; the experiment
modules (offline, online, gmm) return plain rows, `tables` and `plots` turn them into files.
"""
