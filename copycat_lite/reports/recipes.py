"""Choosing a recipe on validation data: the OURS - BCOH offline gap of each recorded variant (issue 41).

The rule is pre-registered in ``data/results/lite/mujoco-design.md``; these functions apply it to
whatever records exist, so that the choice re-makes from the records alone. They read only each
run's validation action MSE at its kept weights (and OURS's residual MSE where the record keeps it),
never a return.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..experiments.world_spec import variant_world
from ..records import load_records, record_set
from .tables import variant_worlds
from .training_sets import record_digest

PRESET_LABEL = "(the preset)"
REFERENCE_METHOD = "OURS-no-stop-gradient"  # the reference: OURS without its cure, on the preset's settings
ADMISSIBLE_WORSENING = 0.05  # a recipe may make BCSO's and BCOH's fit at most 5% worse than the preset's
TIE = 0.02  # candidates whose mean relative gaps lie this close to the smallest are a tie


def recipe_gaps(preset: str | None, task: str, seeds=(0, 1), root: Path | None = None,
                base: dict | None = None, variants: list[dict] | None = None) -> list[dict]:
    """One row per (variant, seed) of ``task``: OURS's, BCOH's and BCSO's validation action MSE and the gap.

    ``base``: the settings every candidate shares, when the study is one of a variant world
    (the toy world's crossing: ``{"crossing": True}``); its runs stand where the preset's do,
    and its row's ``variant`` is its settings. ``variants``: the candidates, as settings on
    top of ``base`` (``[{"velocity_weight": 0.05}]``); None: every recorded variant of ``task``
    (with no ``base`` only). A candidate's ``variant`` names its settings beyond ``base``.

    A variant is the preset's world (``variant`` :data:`PRESET_LABEL`) or one of its recorded
    ``sweep --set`` variants; the preset's runs of :data:`REFERENCE_METHOD` form one more row set
    (``reference`` True). A variant without its own BCOH (or BCSO) runs, one that changes OURS
    alone, is read against the preset's (``bcoh_from`` ``"preset"``). ``gap`` is OURS − BCOH and
    ``relative_gap`` that over the preset's BCOH MSE on the seed; a pair whose validation actions'
    digests differ is on other rows and has ``gap`` None (``same_rows`` False).
    ``ours_residual_mse``: OURS's residual validation MSE where the record keeps it (``val_terms``).
    """
    name = record_set(preset)
    base = dict(base or {})
    base_world = variant_world(task, base)
    if variants is None:
        if base:
            raise ValueError("a study on a base variant names its candidates (variants=[...])")
        worlds = variant_worlds(name, task, root)
    else:
        worlds = [base_world] + [variant_world(task, {**base, **v}) for v in variants]
    runs = {world: {(r["method"], r["seed"]): r for r in load_records(name, world, root=root)} for world in worlds}
    preset_runs = runs[base_world]
    base_items = set(base_world[len(task) + 1:].split(",")) if base else set()
    rows = []

    def label(world):
        if world == base_world:
            return base_world[len(task) + 1:] if base else PRESET_LABEL
        return ",".join(item for item in world[len(task) + 1:].split(",") if item not in base_items)

    def mse(record):
        return None if record is None else record["metrics"]["val_action_mse"]

    for world, found in runs.items():
        methods = [("OURS", False)] + ([(REFERENCE_METHOD, True)] if world == base_world else [])
        for ours_method, reference in methods:
            for seed in seeds:
                ours = found.get((ours_method, seed))
                if ours is None:
                    continue
                own = found.get(("BCOH", seed))
                bcoh = own or preset_runs.get(("BCOH", seed))
                bcso = found.get(("BCSO", seed)) or preset_runs.get(("BCSO", seed))
                base_bcoh, base_bcso = preset_runs.get(("BCOH", seed)), preset_runs.get(("BCSO", seed))
                same_rows = bcoh is not None and record_digest(ours, "val") == record_digest(bcoh, "val")
                gap = mse(ours) - mse(bcoh) if same_rows else None
                rows.append({
                    "task": task, "world": world, "seed": seed, "reference": reference,
                    "variant": label(world) + (f", {ours_method}" if reference else ""),
                    "changes": 0 if world == base_world else len(label(world).split(",")),
                    "ours": mse(ours), "bcoh": mse(bcoh), "bcso": mse(bcso),
                    "bcoh_preset": mse(base_bcoh), "bcso_preset": mse(base_bcso),
                    "bcoh_from": "variant" if own is not None else "preset", "same_rows": same_rows, "gap": gap,
                    "relative_gap": None if gap is None or base_bcoh is None else gap / mse(base_bcoh),
                    "ours_residual_mse": (ours["metrics"].get("val_terms") or {}).get("residual_mse"),
                })
    return rows


def choose_recipe(rows: list[dict], worsening: float = ADMISSIBLE_WORSENING, tie: float = TIE) -> dict:
    """The pre-registered rule on :func:`recipe_gaps` rows (of one or more tasks).

    Per candidate variant (the references aside): its mean relative gap over the design seeds on each
    task, and whether it is *admissible* (BCSO's and BCOH's mean MSE at most ``worsening`` above the
    preset's on every task it ran). The choice: among admissible candidates, averaged over the tasks
    every admissible candidate ran on, the smallest mean relative gap; candidates within ``tie`` of it
    are a tie, won by the fewest changed settings (the preset first). Returns ``{"candidates": [...],
    "tasks": [...], "chosen": variant or None}``; each candidate ``{"variant", "changes", "per_task":
    {task: mean relative gap}, "admissible", "mean_relative_gap"}``.
    """
    candidates: dict[str, dict] = {}
    for r in rows:
        if r["reference"] or r["relative_gap"] is None:
            continue
        c = candidates.setdefault(r["variant"], {"variant": r["variant"], "changes": r["changes"], "gaps": {},
                                                 "worse": {}})
        c["gaps"].setdefault(r["task"], []).append(r["relative_gap"])
        for method in ("bcoh", "bcso"):
            if r[method] is not None and r[f"{method}_preset"] is not None:
                c["worse"].setdefault((r["task"], method), []).append((r[method], r[f"{method}_preset"]))
    out = []
    for c in candidates.values():
        admissible = all(np.mean([v for v, _ in pairs]) <= (1 + worsening) * np.mean([b for _, b in pairs])
                         for pairs in c["worse"].values())
        out.append({"variant": c["variant"], "changes": c["changes"], "admissible": bool(admissible),
                    "per_task": {t: float(np.mean(g)) for t, g in c["gaps"].items()}})
    admissible = [c for c in out if c["admissible"]]
    tasks = sorted(set.intersection(*(set(c["per_task"]) for c in admissible))) if admissible else []
    for c in out:
        shared = [c["per_task"][t] for t in tasks if t in c["per_task"]]
        c["mean_relative_gap"] = float(np.mean(shared)) if tasks and len(shared) == len(tasks) else None
    ranked = sorted((c for c in admissible if c["mean_relative_gap"] is not None),
                    key=lambda c: c["mean_relative_gap"])
    chosen = None
    if ranked:
        best = ranked[0]["mean_relative_gap"]
        tied = [c for c in ranked if c["mean_relative_gap"] <= best + tie]
        chosen = min(tied, key=lambda c: (c["changes"], c["mean_relative_gap"]))["variant"]
    return {"candidates": sorted(out, key=lambda c: (c["changes"], c["variant"])), "tasks": tasks, "chosen": chosen}
