"""Settings for every test, in-process and under pytest-xdist's workers alike.

- Headless rendering (EGL, Mesa) unless the caller chose another backend.
- One BLAS thread, as the ``lapservo`` CLI sets it: the numbers of an in-process run and of a
  CLI subprocess come from the same arithmetic, and two xdist workers do not each start a BLAS
  thread per core on a 2-core machine. Set before numpy is imported by any test module.

The fast tier for the edit-test loop is ``pytest -m "not slow" -n 2 --dist loadfile`` (README);
CI runs every test (``pytest -n 2 --dist loadfile``: a file's tests on one worker, so a
module-scoped scene is built once).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: The test files that take longest (seconds of one worker, ``--durations=0`` on 2 cores,
#: 2026-12-25): ``--dist loadfile`` hands them out first, so that the run does not end with
#: one worker on a long file while the other idles (longest first: 352 -> 339 s simulated).
LONGEST_FILES_FIRST = (
    "tests/test_sweep.py",                    # 92 s: Ray
    "tests/test_cli_faults.py",               # 67 s: CLI subprocesses
    "tests/recording/test_recording_run.py",  # 64 s
    "tests/test_cli_contract.py",             # 61 s
    "tests/test_scripts.py",                  # 44 s
    "tests/learn/test_train.py",              # 34 s: PPO
    "tests/loop/test_oscillation_check.py",   # 23 s
    "tests/tracking/test_klt_scene.py",       # 22 s
    "tests/learn/test_train_signals.py",      # 21 s
    "tests/scene/test_organ_mesh.py",         # 18 s
    "tests/loop/test_pipeline.py",            # 16 s
    "tests/loop/test_estimated_features.py",  # 15 s
)


def pytest_configure(config):
    # pytest-xdist orders the files of --dist loadfile by their number of tests unless told to
    # keep the collection's order, which pytest_collection_modifyitems sets below
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    """The longest files first (:data:`LONGEST_FILES_FIRST`), the others in their collection
    order; a file's tests keep their order (a stable sort)."""
    rank = {path: i for i, path in enumerate(LONGEST_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))
