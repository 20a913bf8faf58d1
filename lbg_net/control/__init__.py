"""Guidance control: modulation, filters, impedance laws, reference paths, limits,
and the local impedance renderer every device runs at its servo rate."""
