"""lbg_net pins numpy to one SIMD dispatch on every x86 host (lbg_net.simd), so the
committed study results reproduce bit for bit on AVX-512 and AVX2 machines alike."""

import json
import subprocess
import sys

import numpy as np

from lbg_net.simd import ENV, PORTABLE_DISABLE, simd_in_use

PROBE = ("import json, lbg_net, numpy; from lbg_net.simd import simd_in_use; "
         "x = numpy.linspace(-20, 20, 4097); "
         "print(json.dumps([simd_in_use(), numpy.exp(x).tobytes().hex()]))")


def _probe(env_value):
    import os

    env = {k: v for k, v in os.environ.items() if k != ENV}
    if env_value is not None:
        env[ENV] = env_value
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env,
                         timeout=120, check=True)
    return json.loads(out.stdout)


def test_importing_lbg_net_keeps_numpy_off_its_avx512_kernels():
    simd, _ = _probe(None)
    assert not [f for f in simd if f.startswith("AVX512")]
    # this test process too (conftest imports lbg_net before numpy)
    assert not [f for f in simd_in_use() if f.startswith("AVX512")]


def test_a_chosen_value_is_kept_and_the_native_dispatch_differs_only_where_the_cpu_has_avx512():
    pinned_simd, pinned_exp = _probe(None)
    native_simd, native_exp = _probe("")
    assert set(pinned_simd) <= set(native_simd)
    has_avx512 = any(f.startswith("AVX512") for f in native_simd)
    assert (native_simd != pinned_simd) == has_avx512
    if not has_avx512:  # the same kernels, the same bits
        assert native_exp == pinned_exp
    again = _probe(PORTABLE_DISABLE)
    assert again == [pinned_simd, pinned_exp]


def test_the_pinned_exp_is_the_portable_one_in_this_process():
    x = np.linspace(-20, 20, 4097)
    assert np.exp(x).tobytes().hex() == _probe(None)[1]
