"""Which demonstrations each record trained on, read from the digests records keep.

The same collection settings gave other demonstrations on another CPU where an expert's
trajectory is chaotic; every record keeps its sets' digests, and these functions tell the sets
apart, say whether a new collection is the one a record set trained on, and pair the runs an
archived set and the grid have both made.
"""

from __future__ import annotations

from pathlib import Path

from ..experiments.worlds import method_order
from ..records import load_records, record_set, record_tasks


def record_digest(record: dict, split: str, key: str = "actions_sha256") -> str | None:
    """A digest of the demonstrations a record trained (``"train"``) or validated (``"val"``) on: of their
    actions (``key="actions_sha256"``) or frames (``"frames_sha256"``); None in records made before they kept it."""
    return record["config"].get("demonstrations", {}).get(split, {}).get(key)


def training_set(record: dict) -> str | None:
    """The name tables give a record's training set: its actions' digest, 12 hex digits (None if not kept)."""
    digest = record_digest(record, "train")
    return digest and digest[:12]


def demonstration_sets(preset: str | None = None, tasks=None, root: Path | None = None) -> list[dict]:
    """Per task, the demonstration sets its records trained on, told apart by their actions' digest.

    The same collection settings gave other demonstrations on another CPU where the expert's
    trajectory is chaotic (float rounding differed in sb3's forward pass; on Ant it changed where
    the expert falls; the exact forward pass, ``expert_inference`` ``exact-sum-1``, is meant to
    end that), and every record keeps the digest of its training set's actions (records made
    before that have ``digest`` None). One row per (task, set): ``digest`` (12 hex digits), ``cpus`` (the
    CPU models of its records) and ``runs`` (method -> seeds).
    """
    name, tasks = record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        sets: dict = {}
        for record in load_records(name, task, root=root):
            digest = training_set(record)
            row = sets.setdefault(digest, {"task": task, "digest": digest,
                                                           "cpus": [], "runs": {}})
            cpu = record["provenance"].get("machine", {}).get("cpu_model", "CPU not recorded")
            if cpu not in row["cpus"]:
                row["cpus"].append(cpu)
            row["runs"].setdefault(record["method"], []).append(record["seed"])
        rows += sorted(sets.values(), key=lambda r: (r["digest"] is None, r["digest"] or ""))
    return rows


def format_demonstration_sets(rows: list[dict]) -> str:
    """One line per task whose records trained on more than one demonstration set (empty if none does)."""
    lines = []
    for task in dict.fromkeys(r["task"] for r in rows):
        sets = [r for r in rows if r["task"] == task]
        if len(sets) < 2:
            continue
        parts = []
        for r in sets:
            runs = ", ".join(f"{m} {'/'.join(map(str, sorted(seeds)))}" for m, seeds in r["runs"].items())
            parts.append(f"{r['digest'] or 'digest not recorded'} ({'; '.join(r['cpus'])}): {runs}")
        lines.append(f"{task}: {len(sets)} demonstration sets. " + " | ".join(parts))
    return "\n".join(lines)


DIGEST_KEYS = tuple((split, key) for split in ("train", "val") for key in ("actions_sha256", "frames_sha256"))


def collection_match(preset: str | None, task: str, digests: dict, root: Path | None = None) -> dict:
    """How a collection compares with the demonstrations a record set's runs of ``task`` trained on.

    ``digests`` is what records keep, ``{split: {"actions_sha256": ..., "frames_sha256": ...}}``
    for ``train`` and ``val``. A re-collection (a new machine, an emptied cache) is the same set
    when all four digests equal a record's. Returns ``same`` and ``other`` (method, seed) pairs,
    ``differs`` (for each ``other`` run, the digests that differ, as ``"train frames"``) and
    ``unrecorded`` (runs made before records kept all four digests; they cannot say).
    """
    records = load_records(record_set(preset), task, root=root)
    out = {"records": len(records), "same": [], "other": [], "differs": [], "unrecorded": []}
    for record in records:
        run = (record["method"], record["seed"])
        recorded = {(s, k): record_digest(record, s, k) for s, k in DIGEST_KEYS}
        if None in recorded.values():
            out["unrecorded"].append(run)
            continue
        differ = [f"{s} {k.split('_')[0]}" for (s, k), d in recorded.items() if d != digests[s][k]]
        if differ:
            out["other"].append(run)
            out["differs"].append(differ)
        else:
            out["same"].append(run)
    return out


def rerun_pairs(archive: str, task: str, preset: str | None = None, root: Path | None = None) -> list[dict]:
    """Each run of an archived record set that ``preset``'s grid has made again: the same method and seed.

    An archive such as ``lite-hopper1`` holds a column's first runs, made on another collection (and
    precision); the grid re-makes them on one. A pair says how far a re-collection alone moves one
    run, to be read against a column's seed-to-seed spread. One row per pair, in method order:
    ``method``, ``seed``, ``return_first``, ``return_now``, ``val_mse_first``, ``val_mse_now``, and
    the training sets' digests ``digest_first`` and ``digest_now`` (None where not recorded).
    """
    first = {(r["method"], r["seed"]): r for r in load_records(record_set(archive), task, root=root)}
    now = {(r["method"], r["seed"]): r for r in load_records(record_set(preset), task, root=root)}
    rows = []
    for method, seed in sorted(set(first) & set(now), key=lambda k: (method_order(k[0]), k[1])):
        a, b = first[method, seed], now[method, seed]
        rows.append({"method": method, "seed": seed,
                     "return_first": a["metrics"]["mean_return"], "return_now": b["metrics"]["mean_return"],
                     "val_mse_first": a["metrics"]["val_action_mse"], "val_mse_now": b["metrics"]["val_action_mse"],
                     "digest_first": training_set(a), "digest_now": training_set(b)})
    return rows


def paired_seeds(preset: str | None, task: str, a: str, b: str, root: Path | None = None) -> list[dict]:
    """Methods ``a`` and ``b`` seed by seed, on the seeds both have recorded on ``task``.

    For a reading that pairs two methods' runs rather than their means: DAgger's round 0 trains as
    BCOH does, with the same seed, so DAgger against BCOH on one seed shows what its later rounds
    did. One row per common seed: ``seed``, ``return_a``, ``return_b``, ``val_mse_a``, ``val_mse_b``.
    """
    runs = {m: {r["seed"]: r["metrics"] for r in load_records(record_set(preset), task, m, root=root)} for m in (a, b)}
    return [{"seed": seed, "return_a": runs[a][seed]["mean_return"], "return_b": runs[b][seed]["mean_return"],
             "val_mse_a": runs[a][seed]["val_action_mse"], "val_mse_b": runs[b][seed]["val_action_mse"]}
            for seed in sorted(set(runs[a]) & set(runs[b]))]
