"""Physical constants shared by every model (SI units)."""

GRAVITY_MPS2 = 9.81
"""Standard gravity [m/s^2] (the dissertation's g)."""

AIR_DENSITY_KGPM3 = 1.225
"""Air density at sea level, 15 degC [kg/m^3]."""

MPH_TO_MPS = 0.44704
"""One mile per hour in m/s."""

STEP_S = 0.02
"""The episode step: 50 Hz, the dissertation's sampling rate (section 2.3.4) [s]."""
