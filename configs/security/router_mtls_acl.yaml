# Mutual TLS + access control: identities are certificate common names
# (operator.rig1, compute.rig1, robot.rig1, monitor.rig1); everything else is denied.
# Services must be clients of this router (mode: client) so every message crosses it.
session:
  listen: [tls/127.0.0.1:7447]
  multicast: false
  gossip: false
  tls: {root_ca: pki/ca.crt, cert: pki/router.crt, key: pki/router.key, mutual: true}
  access_control: acl_rig1.yaml
