"""Running setups: the launcher, watching, demos, fault injection, fuzzing and network namespaces; may import every layer below the CLI."""
