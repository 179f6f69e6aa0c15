"""Sweep and PSO files (TOML) of the paper's figures, shipped as `mjxswarm.sweeps` so that
`python -m mjxswarm.sweep` and `python -m mjxswarm.pso` find them after `pip install .`."""
