# Mutual TLS router: both sides show a certificate signed by pki/ca.crt.
# Client session: tls: {root_ca: pki/ca.crt, cert: pki/operator.crt, key: pki/operator.key, mutual: true}
session:
  listen: [tls/127.0.0.1:7447]
  multicast: false
  gossip: false
  tls: {root_ca: pki/ca.crt, cert: pki/router.crt, key: pki/router.key, mutual: true}
