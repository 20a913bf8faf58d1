# TLS router: clients verify the router against pki/ca.crt (server authentication only).
# Make the certificates first:  lbg-net certs init configs/security/pki
# Run:                           lbg-net router configs/security/router_tls.yaml
# Client session (in a setup):   mode: client, connect: [tls/127.0.0.1:7447], tls: {root_ca: .../ca.crt}
session:
  listen: [tls/127.0.0.1:7447]
  multicast: false
  gossip: false
  tls: {root_ca: pki/ca.crt, cert: pki/router.crt, key: pki/router.key}
