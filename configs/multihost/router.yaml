# The multi-host router (mutual TLS + the rig1 access-control policy), in the router's
# network namespace:  lbg-net router configs/multihost/router.yaml
session:
  listen: [tls/10.77.0.1:7447]
  multicast: false
  gossip: false
  lease_ms: 200
  tls: {root_ca: ../security/pki/ca.crt, cert: ../security/pki/router.crt, key: ../security/pki/router.key,
        mutual: true}
  access_control: ../security/acl_rig1.yaml
