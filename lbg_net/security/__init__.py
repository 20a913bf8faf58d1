"""TLS certificates, authentication files and access-control policies (certs and preflight sit below the bus, which checks files with them; the rest above the services)."""
