"""Simulated people and worlds (operators, obstacle worlds, device plants, the drilling world); imports control and bus only, never devices."""
