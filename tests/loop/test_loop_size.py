"""``ClosedLoop`` stays a small stepper (issue 19: at most 250 lines; its stages, initializers,
ground truth and observer pump live in modules of their own)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src" / "lapservo" / "loop" / "closed_loop.py"


def test_closed_loop_is_at_most_250_lines():
    cls = next(n for n in ast.walk(ast.parse(SRC.read_text()))
               if isinstance(n, ast.ClassDef) and n.name == "ClosedLoop")
    assert cls.end_lineno - cls.lineno + 1 <= 250
