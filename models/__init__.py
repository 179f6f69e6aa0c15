"""MJCF templates of the e-puck, the arena and the events (shipped as `mjxswarm.models`).

`mjxswarm.physics.mjx.mjcf(config)` fills them in for N robots and M events.
"""
