"""Guidance control (imports bus messages and config only): modulation, filters, impedance laws,
reference paths, limits, skid-steer kinematics, and the local impedance renderers every device
runs at its servo rate."""
