"""The paper's claims checked on the records: a difference of means, its standard error, a verdict.

The claims themselves are data, ``data/paper/claims.json`` beside the paper's tables: each
says method ``a`` scores higher than method ``b`` (Table 3's, Table 10's and the ablations').
"""

from __future__ import annotations

import json
from functools import lru_cache
from itertools import combinations
from pathlib import Path

import numpy as np

from ..experiments.worlds import method_order
from ..paper import PAPER_METHODS
from ..paths import DATA_DIR
from ..presets import EXTRA_TASKS, MAIN_TASKS, get_preset
from ..records import (
    analysis_world,
    load_records,
    record_set,
    record_set_preset,
    record_tasks,
)
from .tables import paper_rewards, paper_table4

PAPER_CLAIMS = DATA_DIR / "paper" / "claims.json"


@lru_cache(maxsize=1)
def _claims() -> dict:
    return json.loads(PAPER_CLAIMS.read_text())


def paper_claims(table: str) -> tuple[tuple[str, str, str], ...]:
    """The paper's claims of ``table`` (``table3``, ``table10``, ``ablations``) as ``(a, b, claim)``: a above b."""
    return tuple((c["a"], c["b"], c["claim"]) for c in _claims()[table])


def claim_pair(claim_id: str, table: str = "table3") -> tuple[str, str]:
    """The ``(a, b)`` of one claim by its id in ``data/paper/claims.json`` (e.g. ``fixes_copycat``)."""
    for c in _claims()[table]:
        if c["id"] == claim_id:
            return c["a"], c["b"]
    raise KeyError(f"no claim {claim_id!r} in {table}; known: {', '.join(c['id'] for c in _claims()[table])}")


# the paper's ordering claims of Table 3 (Sec. 5.2) and of the appendix's Table 10
TABLE3_CLAIMS = paper_claims("table3")
TABLE10_CLAIMS = paper_claims("table10")
# the paper's claims about its ablations (Table 5, the appendix)
ABLATION_CLAIMS = paper_claims("ablations")


# The fewest seeds per method a verdict is given on. With two seeds a method's std has one degree of
# freedom: its standard error is itself a guess (a Welch t-test's 5% critical value there is 4.3 to
# 12.7, not 2), so two standard errors would say "yes" on noise. Three seeds is the paper's own count.
MIN_VERDICT_SEEDS = 3


def claim_verdicts(preset: str | None = None, tasks=None, claims=None, standard_errors: float = 2.0,
                   seeds=None, root: Path | None = None) -> list[dict]:
    """Each of the paper's ordering claims, per task, checked on the records.

    For claim "a > b": the difference of the mean returns over seeds and its standard error
    ``sqrt(s_a^2/n_a + s_b^2/n_b)`` (sample stds). ``verdict``: ``"yes"`` where the difference
    has the paper's sign on that task (its Table 3's a - b; "a > b" where the paper has no
    number, e.g. OURS > BCSO is the sign of its table too) and exceeds ``standard_errors``
    standard errors, ``"no"`` where it has the opposite sign by as much, ``"unclear"`` in between,
    ``"n/a"`` with fewer than :data:`MIN_VERDICT_SEEDS` seeds of either (``diff`` and ``se`` are
    still given from 2 seeds on, to read, not to judge). (On Hopper the paper has Keyframe above OURS,
    951 vs 894: there the claim checked is the paper's ordering, Keyframe > OURS.)
    ``seeds``: only records of these seeds (the design or the confirmation seeds). ``claims``:
    default :data:`TABLE3_CLAIMS` on Table 3's tasks, :data:`TABLE10_CLAIMS` on Table 10's.
    """
    name, tasks = record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        returns: dict[str, np.ndarray] = {}
        for record in load_records(name, task, root=root):
            if seeds is None or record["seed"] in set(seeds):
                returns.setdefault(record["method"], []).append(record["metrics"]["mean_return"])
        paper, paper_task = paper_rewards(task)
        for a, b, claim in claims or (TABLE10_CLAIMS if task in EXTRA_TASKS else TABLE3_CLAIMS):
            va, vb = np.array(returns.get(a, [])), np.array(returns.get(b, []))
            row = {"claim": claim, "a": a, "b": b, "task": task, "n_a": len(va), "n_b": len(vb), "diff": None,
                   "se": None, "verdict": "n/a", "paper_diff": None}
            if paper_task is not None and a in paper["methods"] and b in paper["methods"]:
                row["paper_diff"] = paper_task["mean"][paper["methods"].index(a)] - paper_task["mean"][paper["methods"].index(b)]
            row.update(two_sample_verdict(va, vb, row["paper_diff"], standard_errors))
            rows.append(row)
    return rows


def record_verdicts(records: list[dict], claims=None, metric: str = "success_rate", task: str | None = None,
                    standard_errors: float = 2.0) -> list[dict]:
    """The claims ``(a, b, words)`` (default: Table 3's) checked on ``records`` as ``a > b`` in ``metric``.

    For worlds the paper has no numbers for (the toy world and its variants), on whatever seeds
    ``records`` hold (pass the design or the confirmation seeds' records to judge them apart).
    One row per claim whose two methods both have records, in :func:`plots.verdict_chart`'s shape:
    ``claim``, ``task`` (the chart's panel), ``a``, ``b``, ``n_a``, ``n_b``, ``diff``, ``se``,
    ``verdict`` (:func:`two_sample_verdict`) and ``paper_diff`` (None: the claim's sign is ``a > b``).
    """
    values: dict[str, list[float]] = {}
    for r in records:
        value = r["metrics"].get(metric)
        if value is not None:
            values.setdefault(r["method"], []).append(float(value))
    rows = []
    for a, b, words in (TABLE3_CLAIMS if claims is None else claims):
        if a not in values or b not in values:
            continue
        va, vb = np.asarray(values[a]), np.asarray(values[b])
        rows.append({"claim": words, "task": task, "a": a, "b": b, "n_a": len(va), "n_b": len(vb), "paper_diff": None,
                     **two_sample_verdict(va, vb, None, standard_errors)})
    return rows


def two_sample_verdict(va: np.ndarray, vb: np.ndarray, paper_diff: float | None, standard_errors: float) -> dict:
    """``diff`` (mean a - mean b), its standard error and the verdict on the paper's sign (see :func:`claim_verdicts`)."""
    if len(va) < 2 or len(vb) < 2:
        return {"diff": None, "se": None, "verdict": "n/a"}
    diff = float(va.mean() - vb.mean())
    se = float(np.sqrt(va.var(ddof=1) / len(va) + vb.var(ddof=1) / len(vb)))
    if min(len(va), len(vb)) < MIN_VERDICT_SEEDS:
        return {"diff": diff, "se": se, "verdict": "n/a"}
    agree = (-1.0 if paper_diff is not None and paper_diff < 0 else 1.0) * diff
    verdict = "yes" if agree > standard_errors * se else "no" if agree < -standard_errors * se else "unclear"
    return {"diff": diff, "se": se, "verdict": verdict}


def format_verdicts(rows: list[dict], digits: dict[str, int] | None = None) -> str:
    """:func:`claim_verdicts` as aligned text: claim, task, our a - b ± SE, the paper's a - b, verdict.

    ``digits``: decimals per task (:func:`task_digits`), 0 where not given. A row without a
    verdict says why: no records of one method, or fewer than :data:`MIN_VERDICT_SEEDS` seeds.
    """
    lines = [f"{'claim':58s} {'task':15s} {'ours: a - b':>16s} {'paper: a - b':>13s}  verdict"]
    for r in rows:
        k = (digits or {}).get(r["task"], 0)
        ours = "(no records)" if not min(r["n_a"], r["n_b"]) else "" if r["diff"] is None \
            else f"{r['diff']:7.{k}f} ± {r['se']:<6.{k}f}"
        paper_diff = "" if r["paper_diff"] is None else f"{r['paper_diff']:.{k}f}"
        verdict = r["verdict"]
        if verdict == "n/a" and min(r["n_a"], r["n_b"]):
            verdict = f"n/a (seeds {r['n_a']} and {r['n_b']}; a verdict needs {MIN_VERDICT_SEEDS} of each)"
        lines.append(f"{r['claim']:58s} {r['task']:15s} {ours:>16s} {paper_diff:>13s}  {verdict}")
    return "\n".join(lines)


def verdict_counts(rows: list[dict]) -> dict[str, int]:
    """How many of :func:`claim_verdicts`' rows hold (``yes``), are reversed (``no``) or ``unclear``, how many were
    ``judged`` at all, and how many lack the seeds for a verdict (``without_seeds``)."""
    judged = [r for r in rows if r["verdict"] != "n/a"]
    return {**{v: sum(r["verdict"] == v for r in judged) for v in ("yes", "no", "unclear")},
            "judged": len(judged), "without_seeds": len(rows) - len(judged)}


def ablation_verdicts(rows: list[dict], claims=ABLATION_CLAIMS, standard_errors: float = 2.0) -> list[dict]:
    """Each of the paper's ablation claims checked on :func:`ablation_rows` (2 standard errors and
    :data:`MIN_VERDICT_SEEDS` seeds, as Table 3's)."""
    by_method = {r["method"]: r for r in rows}
    out = []
    for a, b, claim in claims:
        ra, rb = by_method.get(a), by_method.get(b)
        paper_diff = None
        if ra and rb and ra["paper_mean"] is not None and rb["paper_mean"] is not None:
            paper_diff = ra["paper_mean"] - rb["paper_mean"]
        va = np.array(ra["values"] if ra else [], float)
        vb = np.array(rb["values"] if rb else [], float)
        out.append({"claim": claim, "a": a, "b": b, "n_a": len(va), "n_b": len(vb), "paper_diff": paper_diff,
                    **two_sample_verdict(va, vb, paper_diff, standard_errors)})
    return out


def ablation_task(preset: str | None = None, tasks=None, root: Path | None = None) -> dict | None:
    """The MuJoCo-Image task the ablations run on: the one where the recorded grid shows OURS's gain most clearly.

    The rule, written down on 2026-12-17 when Ant had 3 of its 5 seeds and before the last two
    came in: among the tasks (default: Table 3's and Table 10's) where "OURS > BCOH" holds
    (:func:`claim_verdicts`, two standard errors) with the preset's full count of seeds of
    both, the task with the largest difference in standard errors (``holds`` true).

    Its fallback, added the same day when the finer validation interval (``eval_epochs``) took
    Ant's gain below two standard errors and no task passed: the task whose OURS - BCOH is
    largest in standard errors among those with every seed and a positive difference, with
    ``holds`` false, so the ablations still say what each part does to the return where OURS
    comes closest to a gain. ``None`` where OURS is nowhere above BCOH. Returns that claim's
    row, with ``z`` (diff / se) and ``holds``.
    """
    name = record_set(preset)
    full = len(get_preset(record_set_preset(name)).mujoco.seeds)
    tasks = (*MAIN_TASKS, *EXTRA_TASKS) if tasks is None else tuple(tasks)
    rows = [{**r, "z": r["diff"] / r["se"]} for r in claim_verdicts(name, tasks=tasks, root=root)
            if (r["a"], r["b"]) == claim_pair("fixes_copycat") and min(r["n_a"], r["n_b"]) >= full and r["se"] > 0]
    held = [r for r in rows if r["verdict"] == "yes"]
    if held:
        return {**max(held, key=lambda r: r["z"]), "holds": True}
    ahead = [r for r in rows if r["diff"] > 0]
    return {**max(ahead, key=lambda r: r["z"]), "holds": False} if ahead else None


ORDERING_MEASURES = (("intervention_change_rate", "behaviour change under the intervention", "lower"),
                     ("probe_prev_action_mse", "probe MSE of a_(t-1)", "higher"))


def ordering_verdicts(records: list[dict], methods=PAPER_METHODS) -> list[dict]:
    """For each neighbouring pair of the paper's Table 4 ordering and each measure, whether these records agree.

    The paper: change BCOH > Keyframe > OURS (lower is better) and probe MSE of ``a_{t-1}``
    BCOH < Keyframe < OURS (higher is better). One row per (measure, pair): ``measure``,
    ``label``, ``better_is`` (``lower`` or ``higher``), ``worse`` and ``better`` (the paper's
    order), their means and seed counts, and ``verdict``: ``holds``, ``reversed``, ``too close``
    (the means differ by no more than the larger of the two standard deviations over seeds,
    equal means included), ``no records`` (a method has none) or ``undefined`` (no record of a
    method has the measure).
    """
    grouped: dict[str, list[dict]] = {}
    for r in records:
        grouped.setdefault(r["method"], []).append(r["metrics"])
    out = []
    for key, label, better_is in ORDERING_MEASURES:
        for worse_m, better_m in zip(methods, methods[1:]):
            row = {"measure": key, "label": label, "better_is": better_is, "worse": worse_m, "better": better_m,
                   "worse_mean": None, "better_mean": None, "n_worse": 0, "n_better": 0}
            if worse_m not in grouped or better_m not in grouped:
                out.append({**row, "verdict": "no records"})
                continue
            a = np.array([m[key] for m in grouped[worse_m] if m.get(key) is not None], float)
            b = np.array([m[key] for m in grouped[better_m] if m.get(key) is not None], float)
            if not len(a) or not len(b):
                out.append({**row, "verdict": "undefined"})
                continue
            spread = max(a.std(ddof=1) if len(a) > 1 else 0.0, b.std(ddof=1) if len(b) > 1 else 0.0)
            gap = (b.mean() - a.mean()) * (1 if better_is == "higher" else -1)  # > 0: the paper's order
            verdict = "too close" if abs(gap) <= spread else "holds" if gap > 0 else "reversed"
            out.append({**row, "verdict": verdict, "worse_mean": float(a.mean()), "better_mean": float(b.mean()),
                        "n_worse": len(a), "n_better": len(b)})
    return out


ORDERING_PAPER_KEYS = {"intervention_change_rate": "change_percent", "probe_prev_action_mse": "probe_mse_x1e-2"}


def ordering_chart_rows(records: list[dict], task: str | None = None, methods=PAPER_METHODS,
                        measures=ORDERING_MEASURES, standard_errors: float = 2.0) -> list[dict]:
    """Table 4's orderings as :func:`plots.verdict_chart` rows: every pair of ``methods``, on each measure.

    ``methods`` are in the paper's order, worst first (BCOH, Keyframe, OURS: along it the paper's
    change rates fall and its probe MSEs of ``a_{t-1}`` rise). For each pair ``a`` is the paper's better
    method, ``b`` the worse (claim "a better than b"), on every measure alike, so that one claim has
    one row label on both measures. ``diff`` is ``a - b``, the difference of the seed means in the
    records' unit, ``se`` its standard error ``sqrt(s_a^2/n_a + s_b^2/n_b)``, ``verdict``
    :func:`two_sample_verdict`'s at ``standard_errors`` on the paper's sign (``yes`` / ``no`` / ``unclear``,
    ``n/a`` under :data:`MIN_VERDICT_SEEDS` seeds of either). ``paper_diff``: the paper's Table 4 ``a - b``
    (CARLA) in the records' unit (its % and x 1e-2 divided by 100), negative on a lower-is-better
    measure (the change rate), positive on a higher-is-better one (the probe MSE); where the paper has
    no number for a method it is ``-1e-9`` or ``+1e-9``, the measure's direction. Also ``measure``,
    ``better_is``, ``a``, ``b``, ``n_a``, ``n_b``, ``mean_a``, ``mean_b`` and ``task`` (the chart's panel).
    A pair with no value of a method on a measure gives no row.
    """
    paper = paper_table4()
    rows = []
    for key, _, better_is in measures:
        values = {}
        for method in methods:
            found = [float(r["metrics"][key]) for r in records
                     if r["method"] == method and r["metrics"].get(key) is not None]
            if found:
                values[method] = np.asarray(found)
        sign = 1.0 if better_is == "higher" else -1.0  # the sign of a - b on the paper's side
        for b, a in combinations(methods, 2):  # the paper's order is worst first: the later method is a
            if a not in values or b not in values:
                continue
            paper_key = ORDERING_PAPER_KEYS.get(key)
            paper_diff = sign * 1e-9
            if paper_key and a in paper and b in paper:
                paper_diff = (paper[a][paper_key] - paper[b][paper_key]) / 100
            rows.append({"claim": f"{a} better than {b}", "task": task, "measure": key, "better_is": better_is,
                         "a": a, "b": b, "n_a": len(values[a]), "n_b": len(values[b]),
                         "mean_a": float(values[a].mean()), "mean_b": float(values[b].mean()),
                         "paper_diff": paper_diff,
                         **two_sample_verdict(values[a], values[b], paper_diff, standard_errors)})
    return rows


def history_blind_runs(preset: str | None = None, tasks=None, root: Path | None = None) -> list[dict]:
    """The MuJoCo-Image runs of a method with a history whose action ignores that history entirely.

    Read from the analysis records: the intervention (lesson 5) replaces each validation state's past
    frames and measures how far the (clipped) action moves; a run whose action moved by exactly 0 on every
    one of those states does not read its past frames at all (a network that reads them, however little,
    moves by some float on states whose actions are not all clipped). Its probe of a_{t-1} then sits at
    chance (normalised MSE near 1). BCSO reads ``o_t`` alone and is never listed, and neither is a record
    that does not say whether its method reads a history (``reads_history``, which every MuJoCo-Image
    analysis record has). The usual cause is a stream whose ReLUs all died in training (OURS's memory
    encoder is trained by the residual loss alone, so nothing revives it); such a run is a run of its
    method all the same, and the tables keep it.
    """
    name, tasks = record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        for record in sorted(load_records(name, analysis_world(task), root=root),
                             key=lambda r: (method_order(r["method"]), r["seed"])):
            m = record["metrics"]
            if m.get("reads_history") and m.get("intervention_mean_change") == 0.0:
                rows.append({"task": task, "method": record["method"], "seed": record["seed"],
                             "states": m.get("intervention_states"), "mean_return": m.get("mean_return"),
                             "feature_name": m.get("feature_name"),
                             "probe_prev_action_normalised_mse": m.get("probe_prev_action_normalised_mse")})
    return rows
