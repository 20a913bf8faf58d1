"""Device drivers, one folder per role (wheel, phantom, robot), registered by name in lbg_net.bus.catalog and imported lazily; they import the library, never services."""
