"""TLS certificates, authentication files and access-control policies for lbg sessions."""
