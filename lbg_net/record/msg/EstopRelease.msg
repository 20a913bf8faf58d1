# lbg.EstopRelease v1: lifts an e-stop latch, if a device accepts it (lbg_net.bus.estop_auth).
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string issuer                # common name of the issuer's certificate
float64 wall_time_s          # the issuer's UTC clock, s since the epoch
string nonce                 # random hex string
string certificate_pem       # the issuer's leaf of the rig PKI
string signature_hex         # ECDSA-SHA256 over (rig, issuer, wall_time_s, nonce)
