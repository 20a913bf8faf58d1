"""Where the compiled servo caches its kernels, and how long opening the compiled
simulated stylus and wheel/pedal takes in this process (run it twice: cold, warm).

    python bench/servo_cache_probe.py

A read-only install (site-packages not writable, no writable home), as root, in a
private mount namespace so nothing outside it changes:

    SP=<venv>/lib/python3.11/site-packages; mkdir -p /tmp/rohome
    unshare -m sh -c "mount --bind $SP/lbg_net $SP/lbg_net && mount -o remount,bind,ro $SP/lbg_net &&
      mount --bind /tmp/rohome /tmp/rohome && mount -o remount,bind,ro /tmp/rohome &&
      cd /tmp && for i in 1 2; do env -u NUMBA_CACHE_DIR -u XDG_CACHE_HOME HOME=/tmp/rohome \\
      <venv>/bin/python <repo>/bench/servo_cache_probe.py; done"

(the kernels then cache in ``<tmp>/lbg_net-numba-<uid>``).
"""

import time

t0 = time.perf_counter()
import numba  # noqa: E402

from lbg_net.control.servo.config import ServoConfig  # noqa: E402
from lbg_net.devices.phantom.sim import SimStylus  # noqa: E402
from lbg_net.devices.wheel.sim import SimWheelPedal  # noqa: E402

t1 = time.perf_counter()
stylus = SimStylus()
stylus.use_compiled_servo(ServoConfig())
stylus.open()
stylus.close()
t2 = time.perf_counter()
wheel = SimWheelPedal()
wheel.use_compiled_servo(ServoConfig(rate_hz=500.0, late_threshold_s=1e-3))
wheel.open()
wheel.close()
t3 = time.perf_counter()
print(f"cache dir {numba.config.CACHE_DIR or '(next to the modules)'!r}: imports {t1 - t0:.2f} s, "
      f"stylus servo open+close {t2 - t1:.2f} s, wheel servo open+close {t3 - t2:.2f} s")
