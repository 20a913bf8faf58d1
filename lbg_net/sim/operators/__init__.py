"""Simulated people: expert and novice operators with intent, reaction delay and arm impedance."""
