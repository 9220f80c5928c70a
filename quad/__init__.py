"""quad: a reproducible convex-MPC quadruped study (MuJoCo Go2, OSQP, learned Q tuning).

Importing the package pins BLAS to one thread per process unless the caller has
set the variables already: the controller's matrices are small, and threaded
BLAS made them 5-10x slower with a long tail (measured; see DESIGN.md).
"""

import os as _os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_name, "1")

__version__ = "0.1.0"
