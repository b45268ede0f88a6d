"""Choosing a recipe on validation data: the OURS - BCOH offline gap of each recorded variant (issue 41).

The rule is pre-registered in ``data/results/lite/mujoco-design.md``; these functions apply it to
whatever records exist, so that the choice re-makes from the records alone. They read only each
run's validation action MSE at its kept weights (and OURS's residual MSE where the record keeps it),
never a return.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..experiments.world_spec import variant_world
from ..paths import DATA_DIR
from ..records import git_commit, load_records, machine_description, now_iso, record_set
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
                    "ours_val_digest": record_digest(ours, "val"),
                    "ours_ms_per_iteration": ours["metrics"].get("ms_per_iteration"),
                    # beside, never read by the rule
                    "ours_return": ours["metrics"].get("mean_return"),
                    "bcoh_return": None if bcoh is None else bcoh["metrics"].get("mean_return"),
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


# -- the diagnosis's table: what each variant did to the gap, and what the memory learnt -------------

# E[r²] of each validation set, by its actions' digest: a property of the set (the same on every CPU since the
# exact expert forward pass), not of a record set, so it sits beside the collections' digests
BASELINES = DATA_DIR / "reference" / "residual_baselines.json"


def baselines_path(root: Path | None = None) -> Path:
    """Where E[r²] is recorded (``root``: another folder holding ``residual_baselines.json``, for tests)."""
    return BASELINES if root is None else Path(root) / BASELINES.name


def read_residual_baselines(root: Path | None = None) -> dict[str, dict]:
    """The recorded E[r²] of each validation set, by its actions' digest ({} before any was measured)."""
    path = baselines_path(root)
    return json.loads(path.read_text())["sets"] if path.exists() else {}


def measure_residual_baselines(preset: str | None, tasks, root: Path | None = None) -> dict[str, dict]:
    """Measure E[r²] on each task's validation set (collecting it if the cache lacks it) and record it.

    Keyed by the set's actions' digest, the one every record keeps: a record reads the baseline of
    the rows it was validated on, and a set made on another CPU is another key. Returns the file's sets.
    """
    from ..analysis.action_change import predict_zero_residual_mse
    from ..experiments.worlds import make_world

    path = baselines_path(root)
    sets = read_residual_baselines(root)
    for task in tasks:
        _, val = make_world(task, preset).demonstrations(progress=True, verbose=False)
        digest = val.digests()["actions_sha256"]
        sets[digest] = {"task": task, "preset": record_set(preset), "rows": len(val),
                        "predict_zero_residual_mse": predict_zero_residual_mse(val), "measured": now_iso()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"what": "E[r^2] = mean((a_t - a_(t-1))^2) over each validation set's rows "
                                        "(a_(-1) = 0 at episode starts), keyed by the set's actions_sha256",
                                "command": "python -m copycat_lite recipe --measure --worlds TASK ...",
                                "commit": git_commit(), "machine": machine_description(),
                                "sets": dict(sorted(sets.items()))}, indent=1) + "\n")
    return sets


def diagnosis_rows(rows: list[dict], baselines: dict[str, dict] | None = None) -> list[dict]:
    """:func:`recipe_gaps` rows (any tasks) as one row per (task, variant): means over its seeds.

    ``gap`` and ``relative_gap`` as the rule reads them; ``bcoh_vs_preset`` and ``bcso_vs_preset``
    the baselines' MSE over the preset's (the admissibility test: at most 1.05); ``residual_mse``
    OURS's residual validation MSE and ``residual_vs_zero`` that over E[r²] of its validation rows
    (``baselines``: :func:`read_residual_baselines`; None where unmeasured); OURS's ms per iteration;
    OURS's and BCOH's mean returns, beside (never read by the rule).
    """
    baselines = baselines or {}
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["variant"]), []).append(r)

    def mean(values):
        values = [v for v in values if v is not None]
        return float(np.mean(values)) if values else None

    def ratio(a, b):
        return None if a is None or b is None else a / b

    out = []
    for (task, variant), found in groups.items():
        zero = mean([(baselines.get(r["ours_val_digest"]) or {}).get("predict_zero_residual_mse") for r in found])
        residual = mean([r["ours_residual_mse"] for r in found])
        out.append({
            "task": task, "variant": variant, "reference": found[0]["reference"], "changes": found[0]["changes"],
            "seeds": sorted(r["seed"] for r in found), "ours": mean([r["ours"] for r in found]),
            "bcoh": mean([r["bcoh"] for r in found]), "gap": mean([r["gap"] for r in found]),
            "relative_gap": mean([r["relative_gap"] for r in found]),
            "bcoh_vs_preset": ratio(mean([r["bcoh"] for r in found]), mean([r["bcoh_preset"] for r in found])),
            "bcso_vs_preset": ratio(mean([r["bcso"] for r in found]), mean([r["bcso_preset"] for r in found])),
            "residual_mse": residual, "predict_zero_mse": zero, "residual_vs_zero": ratio(residual, zero),
            "ours_ms_per_iteration": mean([r["ours_ms_per_iteration"] for r in found]),
            "ours_return": mean([r["ours_return"] for r in found]), "bcoh_return": mean([r["bcoh_return"] for r in found]),
        })
    return out


def format_diagnosis(rows: list[dict]) -> str:
    """:func:`diagnosis_rows` as a markdown table."""
    def f(value, spec):
        return "n/a" if value is None else format(value, spec)

    lines = ["| task | variant | seeds | OURS MSE | BCOH MSE | gap | relative gap | BCOH / preset | BCSO / preset "
             "| residual MSE | E[r²] | residual / E[r²] | OURS ms/it | OURS return | BCOH return |",
             "|" + "---|" * 15]
    for r in rows:
        lines.append(f"| {r['task']} | {r['variant']} | {','.join(map(str, r['seeds']))} | {f(r['ours'], '.4f')} "
                     f"| {f(r['bcoh'], '.4f')} | {f(r['gap'], '+.4f')} | {f(r['relative_gap'], '+.3f')} "
                     f"| {f(r['bcoh_vs_preset'], '.3f')} | {f(r['bcso_vs_preset'], '.3f')} | {f(r['residual_mse'], '.4f')} "
                     f"| {f(r['predict_zero_mse'], '.4f')} | {f(r['residual_vs_zero'], '.2f')} "
                     f"| {f(r['ours_ms_per_iteration'], '.1f')} | {f(r['ours_return'], '.0f')} | {f(r['bcoh_return'], '.0f')} |")
    return "\n".join(lines)



def format_choice(choice: dict) -> str:
    """:func:`choose_recipe`'s answer in lines: the choice, then each candidate's gaps."""
    def gap(value):
        return "n/a" if value is None else format(value, "+.3f")

    lines = [f"chosen on {', '.join(choice['tasks']) or 'no task every candidate ran on'}: {choice['chosen']}"]
    for c in choice["candidates"]:
        lines.append(f"  {c['variant']:28s} {'admissible' if c['admissible'] else 'inadmissible':12s} "
                     f"mean relative gap {gap(c['mean_relative_gap'])}   "
                     + "  ".join(f"{t}: {g:+.3f}" for t, g in c["per_task"].items()))
    return "\n".join(lines)
