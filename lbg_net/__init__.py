"""lbg_net: learning-based haptic guidance over Zenoh."""

from lbg_net.simd import pin_portable_simd

# before anything imports numpy: one kernel dispatch on every x86 host (lbg_net.simd)
pin_portable_simd()
