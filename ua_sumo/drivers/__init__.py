"""Driver models of the ego: car following, pedals, ACC-like modes, desired speed, the "human".

Longitudinal part (this package's ``gipps``, ``pedals``, ``acc``, ``desired_speed``, ``human``,
``population``, ``lead_traces``) and lateral part (``lane_change``, ``aggressiveness``,
``steering``). Nothing here imports SUMO: drivers read a ``WorldSnapshot`` and return pedals and
steering.
"""

from ua_sumo.drivers.human import HumanDriver, build_human_driver

__all__ = ["HumanDriver", "build_human_driver"]
