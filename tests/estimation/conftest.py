import os
import sys
from pathlib import Path

# The estimators solve small dense systems (P ~ 66): a multi-threaded BLAS on a shared machine
# makes them ~10x slower (as `lapservo` itself, lapservo/cli.py, pin one thread). Effective
# only when numpy is not imported yet, e.g. `pytest tests/estimation`.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

sys.path.insert(0, str(Path(__file__).parent))  # the synthetic cases (tests/estimation/estimation_cases.py; not "synthetic": tests/tracking has one)
