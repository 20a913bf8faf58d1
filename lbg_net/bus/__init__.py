"""The bus layer: message types, typed config, Zenoh transport, the service runtime and the service catalog; imports nothing of lbg_net but errors."""
