"""Test-session setup: one floating-point path on every x86-64 machine of this project's kind.

numpy sends some of its loops (its SIMD math functions among them) to AVX-512 code on CPUs that have it, and
OpenBLAS chooses its kernels by the CPU; both change the last bits of results. The closed loop's MILPs break
ties between equally good plans by those bits, so a golden file's numbers (``tests/data/*_results.json``)
hold only on the floating-point path that wrote them. The suite therefore runs numpy without its AVX-512
dispatch targets and OpenBLAS with its Haswell (AVX2) kernels, the path of a CPU without AVX-512. This module
is imported before numpy, and every process the tests start inherits the environment
(docs/decisions.md, "One floating-point path for the golden files").
"""

from __future__ import annotations

import os
import sys

#: Environment of the suite's floating-point path (name -> value), read by numpy and OpenBLAS at import.
NUMERIC_PATH_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
}

if "numpy" not in sys.modules:
    os.environ.update(NUMERIC_PATH_ENV)
