"""Do the seeds of a sweep draw different scenarios? Decided from the drawn scenarios.

For each run, :func:`lapservo.scenario.draw` gives the scenario its seed draws from the run's
resolved ``[randomize]`` section; :func:`effective_scenario` keeps the drawn values that change
the run (a breathing phase without breathing, or a retraction onset of an episode without the
retraction, change nothing). When every seed of a (scene, variant) draws the same effective
scenario, an interval over those seeds would only measure nothing (or the tracker's noise
stream), and a paired difference with zero spread would look infinitely significant: the sweep
refuses it (:func:`check_seeds_differ`), unless the user allows it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

from lapservo import scenario as sc
from lapservo.config import config_from_dict, load_config
from lapservo.resources import packaged_scenes, scene_path
from lapservo.schema import ConfigError


def effective_scenario(cfg) -> Callable[[int], str] | None:
    """None when ``cfg`` (a SceneConfig) draws nothing; else a function of the seed giving the
    drawn values that change the run, as a sorted JSON string (comparable)."""
    r = cfg.randomize
    if not (r.enabled and r.randomizes_anything):
        return None

    def at(seed: int) -> str:
        s = sc.draw(r, cfg, seed)
        applied = sc.apply(s, cfg)
        d = {k: v for k, v in s.as_dict().items() if k != "seed"}
        if not applied.breathing.enabled:
            for k in ("breathing_amplitude_m", "breathing_rate_hz", "breathing_phase"):
                d.pop(k, None)
        if not applied.retraction.enabled:
            for k in ("retraction_start_s", "retraction_depth_m", "retraction_region"):
                d.pop(k, None)
        return json.dumps(d, sort_keys=True)

    return at


@dataclass(frozen=True)
class IdenticalSeeds:
    """A (scene, variant) whose seeds all draw the same scenario; ``why`` says how."""

    scene: str
    variant: str
    seeds: tuple[int, ...]
    why: str


def identical_seed_groups(runs) -> list[IdenticalSeeds]:
    """The (scene, variant) groups of ``runs`` (RunSpec) with at least two seeds whose drawn
    scenarios are all the same (one controller's configurations are drawn: the controller
    does not change the scenario)."""
    groups: dict[tuple[str, str], dict[int, object]] = {}
    for r in runs:
        by_seed = groups.setdefault((r.scene, r.variant), {})
        if r.seed not in by_seed:
            by_seed[r.seed] = r
    out = []
    for (scene, variant), by_seed in groups.items():
        if len(by_seed) < 2:
            continue
        first = next(iter(by_seed.values()))
        cfg = config_from_dict(first.config, f"<sweep run {first.run_id}>")
        at = effective_scenario(cfg)
        seeds = tuple(sorted(by_seed))
        if at is None:
            why = ("its [randomize] section is not enabled" if not cfg.randomize.enabled
                   else "[randomize] is enabled but sets no range")
        elif len({at(s) for s in seeds}) == 1:
            why = ("its [randomize] ranges draw the same values for every seed (an empty range, "
                   "or only keys that change nothing here)")
        else:
            continue
        if cfg.tracker.pixel_noise_px > 0 or cfg.tracker.dropout > 0:
            why += " (the seeds differ only in the tracker's noise stream)"
        out.append(IdenticalSeeds(scene, variant, seeds, why))
    return out


def randomized_packaged_scenes() -> list[str]:
    """The packaged scenes whose seeds 0 and 1 draw different scenarios."""
    out = []
    for name in packaged_scenes():
        try:
            at = effective_scenario(load_config(scene_path(name)))
        except ConfigError:
            continue
        if at is not None and at(0) != at(1):
            out.append(name)
    return out


def check_seeds_differ(runs) -> None:
    """Raise ConfigError (one line: which scene, why, which packaged scenes randomize, how to
    go on) when some (scene, variant) of ``runs`` has seeds that all draw the same scenario."""
    bad = identical_seed_groups(runs)
    if not bad:
        return
    b = bad[0]
    seeds = f"{b.seeds[0]}-{b.seeds[-1]}" if len(b.seeds) > 2 else ",".join(map(str, b.seeds))
    more = f" (and {len(bad) - 1} more scene/variant groups)" if len(bad) > 1 else ""
    scenes = ", ".join(randomized_packaged_scenes()) or "none"
    raise ConfigError(
        f"sweep: seeds {seeds} all draw the same scenario for scene {b.scene!r} (variant "
        f"{b.variant}){more}: {b.why}, so every seed repeats one scenario and intervals over "
        f"seeds would say nothing about the scene; use a scene that randomizes (packaged: "
        f"{scenes}), or draw "
        "ranges with --set (e.g. --set randomize.enabled=true --set "
        "'randomize.breathing_phase=[0.0, 1.0]'), or pass --allow-identical-seeds"
    )
