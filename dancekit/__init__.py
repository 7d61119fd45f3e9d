"""dancekit: choreograph music with beat-length pieces of captured dance.

Implements Fan, Xu and Geng, "Example-Based Automatic Music-Driven
Conventional Dance Motion Synthesis", IEEE TVCG 2012.
"""
import os as _os
import sys as _sys

__version__ = "0.1.0"

# numba picks its thread pool at the first parallel launch, from tbb, omp, workqueue in
# that order. On the 2-core machines measured here a parallel region costs ~0.3 ms
# under TBB against ~10 us under OpenMP, which made the threaded DP kernels slower
# than one thread (bench/bench_dp.py), so dancekit asks for OpenMP first unless the
# user chose a layer.
_LAYERS = ["omp", "workqueue", "tbb"]
if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(_os.environ):
    if "numba" in _sys.modules:
        from numba.core import config as _numba_config

        if _numba_config.THREADING_LAYER == "default":
            _numba_config.THREADING_LAYER_PRIORITY = list(_LAYERS)
    else:
        _os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = " ".join(_LAYERS)

from .errors import DancekitError  # noqa: E402,F401
from .hookspecs import hookimpl  # noqa: E402,F401
