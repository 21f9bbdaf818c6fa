import os

# Headless rendering for the scene tests (the CI has no display).
os.environ.setdefault("MUJOCO_GL", "egl")

import sys
from pathlib import Path

# Make the synthetic-sequence helpers importable as a plain module.
sys.path.insert(0, str(Path(__file__).parent))
