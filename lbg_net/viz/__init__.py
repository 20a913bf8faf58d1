"""Rerun logging of telemetry and drilling trials (rerun imported lazily, extra viz)."""
