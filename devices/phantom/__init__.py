"""Haptic stylus drivers (role 'phantom'): base.py is the role, sim.py the simulated twin over lbg_net.sim.world.stylus, openhaptics.py the real device; imports the library, never services."""
