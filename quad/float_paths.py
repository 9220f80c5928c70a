"""Pinned floating-point code paths: the study's bytes do not depend on which x86-64 CPU runs it.

The libraries under the study pick their machine code by the CPU they find, and the code paths
round differently (a sum over 8 lanes of AVX-512 is not a sum over 4 lanes of AVX2):

========================  ===============================================  ======================
library                   what picks the path                              pinned to
========================  ===============================================  ======================
numba (the kernels)       LLVM's target CPU and features (host by default)  ``haswell`` (AVX2, FMA)
numpy (ufuncs, sorting)   its SIMD dispatch (AVX-512 on newer CPUs)         AVX2 (X86_V3)
OpenBLAS (numpy, scipy)   its kernel for the core type                      ``Haswell``
torch (training)          ATen's CPU capability                            ``avx2``
MKL inside torch (GEMM)   MKL's code branch                                 ``AVX2,STRICT`` (CNR)
oneDNN inside torch       its ISA                                           ``AVX2``
========================  ===============================================  ======================

So every x86-64 CPU with AVX2 and FMA (Intel since 2013, AMD since 2017) runs the same code paths
and writes the same bytes. MuJoCo, DAQP and OSQP are compiled C without runtime dispatch: they
need no pin. The pins are environment variables, read by each library when it is imported, so
:func:`pin_float_paths` runs when ``quad`` is imported (quad/__init__.py), before numpy, torch or
numba are: the stage scripts import ``quad`` before any of them, and spawned workers inherit the
environment. A variable the caller has set is left as it is (``ATEN_CPU_CAPABILITY=default make
test`` runs torch's scalar kernels), and ``QUAD_FLOAT_PATHS=host`` leaves every library on its own
choice (faster on some CPUs, not bit for bit with the reference). A CPU without AVX2 and FMA
cannot run the pinned code: there nothing is pinned, and :func:`pin_float_paths` says so once.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import MutableMapping

PINS: dict[str, str] = {
    "NUMBA_CPU_NAME": "haswell",
    "NUMBA_CPU_FEATURES": "",                 # empty: the features of NUMBA_CPU_NAME, not the host's
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "AVX2,STRICT",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
"""The pinned environment: variable -> value (the table in the module docstring)."""
SWITCH = "QUAD_FLOAT_PATHS"
"""``pinned`` (the default) or ``host`` (leave every library on the CPU's own paths)."""
REQUIRED_CPU_FLAGS = ("avx2", "fma")
LIBRARIES = ("numpy", "numba", "torch")


def cpu_flags(cpuinfo: str | None = None) -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (``cpuinfo``: its text, for tests); empty if unreadable."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
                cpuinfo = f.read(1 << 20)
        except OSError:
            return set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


def can_pin(machine: str | None = None, flags: set[str] | None = None) -> bool:
    """Whether this CPU can run the pinned code: x86-64 with AVX2 and FMA."""
    machine = platform.machine() if machine is None else machine
    if machine.lower() not in ("x86_64", "amd64"):
        return False
    flags = cpu_flags() if flags is None else flags
    return all(f in flags for f in REQUIRED_CPU_FLAGS)


def pin_float_paths(environ: MutableMapping[str, str] | None = None, *, pinnable: bool | None = None) -> dict[str, str]:
    """Set every variable of :data:`PINS` that ``environ`` (default os.environ) does not set yet.

    Returns the float-path variables as they are now (set here or by the caller). Nothing is set
    with ``QUAD_FLOAT_PATHS=host``, or where the CPU cannot run the pinned code (a note on stderr).
    Raises ValueError for another value of QUAD_FLOAT_PATHS.
    """
    environ = os.environ if environ is None else environ
    mode = environ.get(SWITCH, "pinned")
    if mode not in ("pinned", "host"):
        raise ValueError(f"{SWITCH}: {mode!r}, expected 'pinned' or 'host'")
    pinnable = can_pin() if pinnable is None else pinnable
    if mode == "pinned" and not pinnable:
        print(f"quad: this CPU ({platform.machine()}) lacks AVX2/FMA: float paths not pinned, outputs are not "
              "bit for bit with the reference", file=sys.stderr)
    if mode == "pinned" and pinnable:
        for name, value in PINS.items():
            environ.setdefault(name, value)
    return {name: environ[name] for name in PINS if name in environ}


def late_libraries() -> list[str]:
    """The float-path libraries imported before the pins were set (their paths are the host's)."""
    return [name for name in LIBRARIES if name in sys.modules]
