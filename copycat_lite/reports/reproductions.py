"""The kept reproductions: recorded runs re-made on another CPU or in another precision
(``python -m copycat_lite reproduce RECORD --save``), read from ``data/reproductions/<set>/``.

One row per reproduction: the record, the CPU kind and precision it was made on and re-made on,
the headline metrics then and now, and the verdict ``reproduce`` gave (identical, within the
spread of the record's column, outside it). The README's reproductions block is this table.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..devices import cpu_kind
from ..paths import REPRODUCTIONS_DIR

REPRODUCTIONS_BEGIN, REPRODUCTIONS_END = "<!-- reproductions:begin -->", "<!-- reproductions:end -->"


def load_reproductions(record_set: str, root: Path | None = None) -> list[dict]:
    """Every kept reproduction of one record set, by world, method, seed and file name (``file`` added)."""
    base = (REPRODUCTIONS_DIR if root is None else Path(root)) / record_set
    return [json.loads(p.read_text()) | {"file": p.name} for p in sorted(base.glob("*/*/seed*.json"))]


def reproduction_rows(record_sets=("lite",), root: Path | None = None) -> list[dict]:
    """One row per kept reproduction of ``record_sets``: what was re-made where, and how close it came."""
    rows = []
    for name in record_sets:
        for rep in load_reproductions(name, root):
            metrics = {m["key"]: m for m in rep["metrics"]}
            score = "success_rate" if "success_rate" in metrics else "mean_return"
            rows.append({"record_set": name, "world": rep["world"], "method": rep["method"], "seed": rep["seed"],
                         "made_on": cpu_kind(rep["record_machine"]), "made_in": rep["record_precision"],
                         "remade_on": cpu_kind(rep["provenance"]["machine"]), "remade_in": rep["precision"],
                         "score": score, "mse": metrics.get("val_action_mse"), "score_row": metrics.get(score),
                         "verdict": rep["verdict"], "minutes": rep["provenance"]["wall_s"] / 60})
    return rows


def _pair(row: dict | None, scale: float = 1.0, fmt: str = "{:.4g}") -> str:
    if row is None or row["recorded"] is None or row["now"] is None:
        return "–"
    text = f"{fmt.format(row['recorded'] * scale)} → {fmt.format(row['now'] * scale)}"
    return text + (f" (seeds' std {fmt.format(row['column_std'] * scale)})" if row.get("column_std") else "")


def format_reproductions(rows: list[dict]) -> str:
    """Markdown: the kept reproductions, one per row."""
    if not rows:
        return "_no reproductions kept yet_"
    lines = ["| record | made on | re-made on | validation action MSE | return or success | verdict |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        is_success = r["score"] == "success_rate"
        score = _pair(r["score_row"], 100.0, "{:.0f}") + (" %" if is_success and r["score_row"] else "")
        lines.append(f"| `{r['world']}` {r['method']} seed {r['seed']} | {r['made_on']}, {r['made_in']} "
                     f"| {r['remade_on']}, {r['remade_in']} | {_pair(r['mse'])} | "
                     f"{score if is_success else _pair(r['score_row'], 1.0, '{:.0f}')} | {r['verdict']} |")
    return "\n".join(lines)
