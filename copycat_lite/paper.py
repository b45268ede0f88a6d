"""The paper's own numbers, read from ``data/paper/tables.json`` (never typed into a notebook)."""

from __future__ import annotations

import json
from functools import lru_cache

from .paths import DATA_DIR

PAPER_TABLES = DATA_DIR / "paper" / "tables.json"
PAPER_METHODS = ("BCOH", "Keyframe", "OURS")  # the methods of the paper's Table 4 (its analyses)


@lru_cache(maxsize=1)
def _load() -> dict:
    return json.loads(PAPER_TABLES.read_text())


def paper_table(name: str) -> dict:
    """One of the paper's tables by key (e.g. ``table1_carla100_action_change``), with its caption."""
    tables = _load()["tables"]
    if name not in tables:
        raise KeyError(f"no paper table {name!r}; known: {', '.join(tables)}")
    return tables[name]


def paper_source() -> str:
    return _load()["source"]
