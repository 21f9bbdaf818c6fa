"""Replication of the thesis's kinematic experiments (ch. 2-5) with the free 6-DoF camera.

``lapservo replicate ch2|ch3|ch4|ch5|all --out DIR [--quick]`` writes, per chapter and experiment,
PNG figures and ``results.json`` under ``DIR/chN/<experiment>/``, a ``DIR/chN/results.json`` per
chapter and ``DIR/results.json`` with everything plus the run times. ``--quick`` uses smaller sizes
(fewer samples, a 2,000-vertex liver) for tests and CI.
"""

from __future__ import annotations

import argparse
import importlib
import time
from pathlib import Path

CHAPTERS = ("ch2", "ch3", "ch4", "ch5")


def run(chapters: list[str], out_dir: Path, quick: bool = False) -> dict:
    """Run the given chapters (``"all"`` expands to every chapter); return their results.

    Returns ``{chapter: {experiment: results}, "timing_s": {chapter: seconds}}``.
    """
    # deferred: matplotlib (lapservo.replicate._common), so that the package face stays light
    from lapservo.replicate._common import single_thread_blas, write_json

    wanted: list[str] = []
    for c in chapters:
        if c == "all":
            wanted += [x for x in CHAPTERS if x not in wanted]
        elif c in CHAPTERS:
            if c not in wanted:
                wanted.append(c)
        else:
            raise ValueError(f"unknown chapter {c!r}: choose from {', '.join(CHAPTERS)} or all")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict = {"quick": quick, "timing_s": {}}
    with single_thread_blas():
        for c in wanted:
            t0 = time.perf_counter()
            mod = importlib.import_module(f"lapservo.replicate.{c}")
            results[c] = mod.run(out_dir, quick=quick)
            results["timing_s"][c] = time.perf_counter() - t0
    results["timing_s"]["total"] = sum(results["timing_s"].values())
    write_json(out_dir / "results.json", results)
    return results


def main(argv: list[str] | None = None) -> int:
    """CLI: ``replicate ch2|ch3|ch4|ch5|all [...] --out DIR [--quick]``; returns an exit code."""
    p = argparse.ArgumentParser(
        prog="lapservo replicate", description="Replicate the thesis's kinematic experiments."
    )
    p.add_argument("chapters", nargs="+", choices=[*CHAPTERS, "all"])
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="small sizes (tests, CI)")
    args = p.parse_args(argv)
    res = run(args.chapters, args.out, quick=args.quick)
    for c, t in res["timing_s"].items():
        print(f"{c:>6}: {t:7.1f} s")
    print(f"results: {args.out / 'results.json'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
