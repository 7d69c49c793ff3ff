"""Test-wide settings.

The workloads here are many small matrix operations (stacks of 3x3..16x16), for
which multithreaded BLAS costs more in synchronisation than it gains: on a busy
2-core machine it made them 5-40x slower. One BLAS thread is set before numpy
is first imported (an explicit setting in the environment wins).
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
