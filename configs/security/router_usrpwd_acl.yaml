# TLS + user/password + access control: identities are user names of users.txt.
session:
  listen: [tls/127.0.0.1:7447]
  multicast: false
  gossip: false
  tls: {root_ca: pki/ca.crt, cert: pki/router.crt, key: pki/router.key}
  auth: {dictionary_file: users.txt}
  access_control: acl_rig1.yaml
