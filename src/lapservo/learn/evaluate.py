"""A saved policy beside the built-in controllers, on the same held-out seeds, paired.

Every entry (the policy, each controller) runs one episode per seed in one env built from the
policy's ``env_kwargs`` (or the given ones), so the scenarios are the same for all. Per episode:
the return, the mean ROI view error and the mean whole view error (px, over the applied frames:
the metrics.json values), the worst RCM error and how it ended. The table holds means with 95 %
t-intervals and the paired differences of each entry to the reference controllers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from lapservo.learn.stats import interval95, paired

METRICS = ("roi_view_error_px", "view_error_px", "return")


def run_episode(env: Any, act: Callable[[Any], Any], seed: int) -> dict:
    """One episode with ``act(obs) -> action`` from episode seed ``seed``."""
    t0 = time.perf_counter()
    obs, _info = env.reset(seed=seed)
    ret, roi, view, rcm, n, end = 0.0, [], [], 0.0, 0, "truncated"
    while True:
        obs, r, term, trunc, info = env.step(act(obs))
        ret += float(r)
        n += 1
        for key, acc in (("roi_view_error_px", roi), ("view_error_px", view)):
            if math.isfinite(info.get(key, math.nan)):
                acc.append(info[key])
        rcm = max(rcm, info.get("rcm_error_mm", 0.0))
        if term or trunc:
            end = info.get("termination", "truncated")
            break
    return {"seed": int(seed), "return": ret,
            "roi_view_error_px": float(np.mean(roi)) if roi else math.nan,
            "view_error_px": float(np.mean(view)) if view else math.nan,
            "rcm_error_mm_max": float(rcm), "steps": n, "end": end,
            "wall_s": round(time.perf_counter() - t0, 3)}


def policy_actor(model: Any) -> Callable[[Any], Any]:
    """The deterministic action of a stable-baselines3 model."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def evaluate(env: Any, actors: dict[str, Callable[[Any], Any]], seeds: Sequence[int],
             progress: Callable[[str], None] | None = None) -> dict[str, list[dict]]:
    """``{name: [episode per seed]}``; ``env`` must be the flattened env (controllers read
    the loop's measurement through ``env.unwrapped``)."""
    out: dict[str, list[dict]] = {}
    for name, act in actors.items():
        out[name] = []
        for s in seeds:
            out[name].append(run_episode(env, act, s))
        if progress is not None:
            progress(f"{name}: {len(seeds)} episodes")
    return out


def summarize(episodes: dict[str, list[dict]], references: Sequence[str]) -> dict:
    """Per entry: each metric's interval over seeds, and its paired difference to each
    reference present (``"<metric>_minus_<ref>"``); the worst RCM error and the early ends."""
    table = {}
    for name, eps in episodes.items():
        row: dict[str, Any] = {m: interval95([e[m] for e in eps]) for m in METRICS}
        refs = list(references)
        for ref in refs:  # a pair of references once: the later one minus the earlier one
            if ref in episodes and ref != name and not (name in refs and refs.index(name) < refs.index(ref)):
                for m in METRICS:
                    row[f"{m}_minus_{ref}"] = paired([e[m] for e in eps],
                                                     [e[m] for e in episodes[ref]])
        row["rcm_error_mm_max"] = max(e["rcm_error_mm_max"] for e in eps)
        row["ended_early"] = sum(e["end"] != "truncated" for e in eps)
        row["n"] = len(eps)
        table[name] = row
    return table
