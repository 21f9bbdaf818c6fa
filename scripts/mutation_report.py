"""Scores of a mutmut run per module and in total, and the surviving mutants.

Reads ``mutmut results --all true`` on stdin (lines ``    NAME: STATUS``); the arguments are
the mutant-name globs of the modules to report (``lapservo.features.points.*``); with
``--pending`` first, it prints instead the names of those not killed yet (unchecked or surviving),
one a line. Used by scripts/mutation.sh. Score = (killed + timeout) / checked; "not checked" mutants are left out
and counted.
"""

from __future__ import annotations

import fnmatch
import sys
from collections import Counter, defaultdict

DETECTED = ("killed", "timeout")


def module_of(name: str) -> str:
    """``lapservo.features.points.x_f__mutmut_3`` -> ``lapservo.features.points``."""
    head = name.split("__mutmut_")[0]
    parts = head.split(".")
    while parts and (parts[-1].startswith("x_") or parts[-1].startswith("xǁ")):
        parts.pop()
    return ".".join(parts)


def main(argv: list[str]) -> int:
    pending = bool(argv) and argv[0] == "--pending"
    globs = (argv[1:] if pending else argv) or ["*"]
    counts: dict[str, Counter] = defaultdict(Counter)
    survivors: list[str] = []
    for line in sys.stdin:
        name, _, status = line.strip().rpartition(": ")
        if not name or not any(fnmatch.fnmatch(name, g) for g in globs):
            continue
        if pending:
            if status not in DETECTED:
                print(name)
            continue
        counts[module_of(name)][status] += 1
        if status not in DETECTED and status != "not checked":
            survivors.append(f"{name}: {status}")
    if pending:
        return 0
    total = Counter()
    print(f"{'module':34s} {'checked':>7s} {'killed':>6s} {'timeout':>7s} {'survived':>8s} "
          f"{'no tests':>8s} {'unchecked':>9s} {'score':>6s}")
    for mod in sorted(counts):
        c = counts[mod]
        total.update(c)
        print(_row(mod, c))
    print(_row("total", total))
    print(f"\n{len(survivors)} not killed (mutmut show NAME shows one):")
    for s in survivors:
        print("  " + s)
    return 0


def _row(label: str, c: Counter) -> str:
    checked = sum(v for k, v in c.items() if k != "not checked")
    det = sum(c[k] for k in DETECTED)
    score = f"{100.0 * det / checked:5.1f}%" if checked else "  -   "
    return (f"{label:34s} {checked:7d} {c['killed']:6d} {c['timeout']:7d} {c['survived']:8d} "
            f"{c['no tests']:8d} {c['not checked']:9d} {score:>6s}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
