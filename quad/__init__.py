"""quad: a reproducible convex-MPC quadruped study (MuJoCo Go2, OSQP, learned Q tuning).

Importing the package pins BLAS to one thread per process unless the caller has
set the variables already: the controller's matrices are small, and threaded
BLAS made them 5-10x slower with a long tail (measured on the 2-core machine of docs/performance.md).

It pins the floating-point code paths of numpy, numba and torch to AVX2 (quad.float_paths), so
the study's bytes do not depend on the x86-64 CPU that runs it; that must happen before those
libraries are imported, so it comes first (an unknown QUAD_FLOAT_PATHS ends the process there: one
line, exit 2).

It also points numba's on-disk cache of the compiled kernels at a folder named by a
hash of the sources that hold them (quad/control, quad/sim). numba checks only the
timestamp of a kernel's own file, so a kernel that calls one from another module
(tick_kernel.end_tick calls wbic.kernel.wbic) would otherwise keep stale machine code
after an edit of the callee.
"""

import os as _os
import sys as _sys
from pathlib import Path as _Path

from quad import float_paths as _float_paths
from quad import sources as _sources

try:
    _float_paths.pin_float_paths()
except ValueError as _exc:       # an unknown QUAD_FLOAT_PATHS: one line, exit 2, before anything runs
    print(f"quad: {_exc}", file=_sys.stderr)
    raise SystemExit(2) from None

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_name, "1")


def _kernel_cache_dir() -> str:
    base = _Path(_os.environ.get("NUMBA_CACHE_DIR") or _sources.PACKAGE / "__pycache__")
    if base.name.startswith("numba-"):   # set by this code in a parent process
        base = base.parent
    return str(base / f"numba-{_sources.source_digest(('control', 'sim'))}")


_cache_dir = _kernel_cache_dir()
if "numba" in _sys.modules:        # numba read its config already: set it there (read again at each compile)
    _sys.modules["numba"].config.CACHE_DIR = _cache_dir
    for _key in ("CPU_NAME", "CPU_FEATURES"):
        if f"NUMBA_{_key}" in _os.environ:
            setattr(_sys.modules["numba"].config, _key, _os.environ[f"NUMBA_{_key}"])
else:
    _os.environ["NUMBA_CACHE_DIR"] = _cache_dir

__version__ = "0.1.0"
