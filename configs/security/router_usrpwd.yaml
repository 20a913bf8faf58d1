# users.txt holds DEVELOPMENT passwords (no comments allowed in it: Zenoh parses every line).
# TLS + user/password router: the link is encrypted (server certificate), clients log in
# with a user of users.txt. Client session: tls: {root_ca: pki/ca.crt},
#   auth: {user: operator-rig1, password: dev-operator-pw}
session:
  listen: [tls/127.0.0.1:7447]
  multicast: false
  gossip: false
  tls: {root_ca: pki/ca.crt, cert: pki/router.crt, key: pki/router.key}
  auth: {dictionary_file: users.txt}
