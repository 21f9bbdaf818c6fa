"""One thread per process for BLAS, OpenMP, OpenCV and torch.

The policy's MLP is tiny (a few 64-unit layers) and the env's solves are small: extra threads
only add contention on a machine with as many processes as cores (the vectorized envs).
"""

from __future__ import annotations

import os

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "OPENCV_FOR_THREADS_NUM")


def pin_threads() -> None:
    """Set the thread variables to 1 (a user's value wins) and ``torch.set_num_threads(1)``.

    Call before numpy does its first BLAS work; the env worker processes call it first thing.
    """
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
    import torch  # torch: deferred

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
