"""Results records: one JSON file per run, with the provenance to make it again.

A record lives at ``data/results/<preset>/<world>/<method>/seed<k>.json`` and holds
``world``, ``method``, ``preset``, ``seed``, ``metrics``, ``config`` and
``provenance`` (``command``, ``git_commit``, ``package_version``, ``started``,
``wall_s``, ``machine``). Tables are computed from records, never typed by hand.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Mapping

from . import __version__
from .paths import REPO_ROOT, RESULTS_DIR
from .presets import UnknownPresetError, get_preset, preset_name

REQUIRED_KEYS = ("world", "method", "preset", "seed", "metrics", "config", "provenance")
PROVENANCE_KEYS = ("command", "git_commit", "package_version", "started", "wall_s", "machine")


class RecordError(ValueError):
    """A record file that is missing, malformed, or does not match what was asked for."""


# Records of a preset's earlier recipes, kept read-only beside the preset's own under
# ``data/results/<name>/`` (nothing writes there): name -> (its preset, what it holds).
ARCHIVES: dict[str, tuple[str, str]] = {
    "lite-recipe1": ("lite", "MuJoCo-Image with the first lite recipe (3000 iterations, fp32, 10 evaluation "
                             "episodes, seeds 0-2), its tuning variants, analyses and the recipe probes of issue 14"),
    "lite-expert1": ("lite", "HalfCheetah-v5 with the converged lite recipe on the demonstrations of the first TRPO "
                             "expert (seed 0, 400k steps, return 1540, upright 1.7% of its steps: it ran on its back; "
                             "data/experts/archive/HalfCheetah-v5-expert1/), BCSO, BCOH and OURS, seeds 0-4"),
    "lite-hopper1": ("lite", "Hopper-v5 with the converged lite recipe on the first machine's collection and in bf16 "
                             "autocast (an AMX CPU; digests not yet recorded), BCSO, BCOH and OURS seeds 0-4, HD and "
                             "Keyframe seeds 0-1; the grid re-runs them on one collection, in the precision of the rest "
                             "of its Hopper column"),
    "lite-walker1": ("lite", "Walker2d-v5 runs of the converged lite recipe made on other machines' collections: "
                             "seed 0 of BCSO, BCOH and OURS in bf16 on an AMX CPU and seed 1 of BCSO and BCOH in fp32 "
                             "(neither kept its CPU model or its demonstrations' digest), BCSO seed 2 and OURS seeds "
                             "1-2 on an AMD EPYC (digest 34c6f2fd, fp32); the grid re-runs them on the collection of "
                             "the rest of its Walker2d column (digest 53c88b0c, fp32)"),
    "lite-humanoid1": ("lite", "Humanoid-v5's first run of the lite recipe, BCSO seed 0 (fp32, an Intel Xeon, digest "
                               "e70046c6), on a collection whose expert actions came from sb3's torch forward pass, "
                               "which gives other bits on another CPU; the grid's Humanoid column is collected with "
                               "the exact forward pass (expert_inference exact-sum-1), the same on any CPU"),
    "lite-grid1": ("lite", "MuJoCo-Image's converged lite grid of Table 3 and Table 10, made on the first collections: the "
                           "seven methods on Hopper-v5, Walker2d-v5 and HalfCheetah-v5 and BCSO, BCOH, Keyframe and OURS on "
                           "Ant-v5, Reacher-v5 and Humanoid-v5, seeds 0-4 each, with lesson 07's Ant ablations (seeds 0-4), "
                           "the variants of those tasks (<task>+KEY=VALUE) and every run's analysis; each task's column "
                           "trained on one collection in fp32, Hopper's, Walker2d's, HalfCheetah's, Ant's and Reacher's "
                           "(digests 4423d46b, 53c88b0c, 2e84efc1, 3f2fcddd, f3b9ed81) made with sb3's torch forward pass "
                           "and trained on Intel Xeons of one model, Humanoid's made with the exact forward pass "
                           "(expert_inference exact-sum-1, digest dbd59910) and trained on two AMD EPYCs; of the variants, "
                           "Walker2d's two runs and Reacher's eval_every=500 BCSO seed 0 were made on an AMD EPYC, on its own "
                           "collections (Walker2d's iterations=1000 run in bf16) and HalfCheetah's four eval_every=500 runs kept neither "
                           "their CPU nor their digest; the preset's grid is re-made on exact-pass collections (issue 41)"),
    "lite-design1": ("lite", "MuJoCo-Image's diagnosis of issue 41 (data/results/lite/mujoco-design.md), made while lite's "
                             "heads were linear and had no velocity term (recipe R0): HalfCheetah-v5 and Hopper-v5, "
                             "BCSO, BCOH and OURS at R0 and at the candidate recipes R1-R4 and R6 (<task>+KEY=VALUE), "
                             "OURS without the stop-gradient at R0, design seeds 0-1, HalfCheetah's seven methods "
                             "at R6, seeds 0-4, and Hopper's BCSO, BCOH and OURS at R6, seeds 2-4 (begun as the "
                             "variant before the preset took it), on exact-pass collections in fp32 on an AVX2 AMD EPYC. The rule chose "
                             "R6; its runs are also filed, as the preset's, in the lite grid (`python -m copycat_lite "
                             "refile`, each record saying so)"),
}


def record_set(name: str | None) -> str:
    """The records to read: a preset's (``smoke``, ``lite``, ``paper``; default ``$COPYCAT_PRESET``) or an archive's."""
    if isinstance(name, str) and name.strip().lower() in ARCHIVES:
        return name.strip().lower()
    try:
        return preset_name(name)
    except UnknownPresetError as err:
        raise UnknownPresetError(f"{err} Archived record sets (read-only): {', '.join(ARCHIVES)}.") from None


def record_set_preset(name: str | None) -> str:
    """The preset whose runs a record set holds (an archive's is the preset it was made with)."""
    name = record_set(name)
    return ARCHIVES[name][0] if name in ARCHIVES else name


def record_tasks(name: str | None, tasks=None) -> tuple[str, tuple[str, ...]]:
    """The record set to read (a preset's or an archive's) and the MuJoCo-Image tasks: ``tasks``, else its
    preset's."""
    name = record_set(name)
    return name, tuple(get_preset(record_set_preset(name)).mujoco.tasks if tasks is None else tasks)


def _safe_name(value: str, what: str) -> str:
    if not isinstance(value, str) or not value or any(c in value for c in "/\\") or value.startswith("."):
        raise RecordError(f"{what} must be a plain non-empty name without slashes, got {value!r}")
    return value


def record_set_of(path: Path) -> str:
    """The record set a record file belongs to: ``data/results/<set>/<world>/<method>/seed<k>.json``."""
    parts = Path(path).resolve().parts
    if len(parts) < 4:
        raise RecordError(f"{path} is not at <set>/<world>/<method>/seed<k>.json")
    return parts[-4]


def record_path(preset: str, world: str, method: str, seed: int, root: Path | None = None) -> Path:
    """Where the record of one run lives."""
    preset = preset_name(preset)
    if not isinstance(seed, int) or seed < 0:
        raise RecordError(f"seed must be a non-negative integer, got {seed!r}")
    root = RESULTS_DIR if root is None else Path(root)
    return root / preset / _safe_name(world, "world") / _safe_name(method, "method") / f"seed{seed}.json"


def analysis_world(world: str) -> str:
    """The ``world`` an analysis record is filed under: ``toy-analysis``, ``Hopper-v5-analysis``, ..."""
    return f"{world}-analysis"


def git_commit() -> str:
    """The checkout's commit (with ``+dirty`` if it has uncommitted changes), or ``unknown``."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=REPO_ROOT, capture_output=True, text=True, check=True, timeout=10,
        ).stdout.strip()
        return commit + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_description() -> dict[str, Any]:
    import torch

    from .devices import cpu_has_bf16, cpu_model, cpu_vector_flags

    return {
        "node": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_model": cpu_model(),
        "cpu_bf16": cpu_has_bf16(),
        "cpu_flags": cpu_vector_flags(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "python": sys.version.split()[0],
        "torch": torch.__version__,
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }


def process_peak_rss_mb() -> float:
    """The most resident memory this process has held so far (MB): an upper bound for the work it did.

    Pages of a memory-mapped demonstration set that the process read count too (they are
    resident while used), so a run over a large set shows what reading it costs.
    """
    import resource

    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kilobytes on Linux
    return round(peak_kb / 1024 * (1 / 1024 if sys.platform == "darwin" else 1), 1)  # macOS counts bytes


def now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _check_finite(metrics: Mapping[str, Any], where: str = "metrics") -> None:
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            _check_finite(value, f"{where}.{key}")
        elif isinstance(value, float) and not math.isfinite(value):
            raise RecordError(f"{where}.{key} is {value}: a record holds finite numbers only")


def write_record(
    *,
    world: str,
    method: str,
    preset: str,
    seed: int,
    metrics: Mapping[str, Any],
    config: Mapping[str, Any],
    command: str,
    started: str,
    wall_s: float,
    root: Path | None = None,
    overwrite: bool = False,
    commit: str | None = None,
    machine: Mapping[str, Any] | None = None,
) -> Path:
    """Write one run's record and return its path.

    ``commit`` is the code's commit as read when the run *started* (a sweep reads
    it once, before its first run); without it the checkout's commit now is used,
    which names the wrong code if commits land while a long run trains. ``machine``
    describes the machine that ran it (default: this one; a cluster's worker says its own).

    An existing record is never replaced unless ``overwrite=True``: a sweep that
    finds a record skips the run, so nothing already saved is lost by accident.
    The file is written to a temporary name first and renamed, so an interrupted
    write never leaves a half record that looks complete.
    """
    path = record_path(preset, world, method, seed, root)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it, or delete it first")
    _check_finite(metrics)
    record = {
        "world": world,
        "method": method,
        "preset": preset_name(preset),
        "seed": seed,
        "metrics": dict(metrics),
        "config": dict(config),
        "provenance": {
            "command": command,
            "git_commit": commit or git_commit(),
            "package_version": __version__,
            "started": started,
            "wall_s": round(float(wall_s), 3),
            "machine": dict(machine) if machine is not None else machine_description(),
        },
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def read_record(path: Path) -> dict[str, Any]:
    """Read and validate one record; a malformed file gives one clear :class:`RecordError`."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise RecordError(f"no record at {path}") from None
    except json.JSONDecodeError as err:
        raise RecordError(f"{path} is not valid JSON ({err}); delete it and rerun the command in its provenance") from None
    if not isinstance(record, dict):
        raise RecordError(f"{path} does not hold a JSON object")
    missing = [k for k in REQUIRED_KEYS if k not in record]
    missing += [f"provenance.{k}" for k in PROVENANCE_KEYS if k not in record.get("provenance", {})]
    if missing:
        raise RecordError(f"{path} lacks {', '.join(missing)}: it is not a copycat-lite record")
    return record


def load_records(preset: str, world: str, method: str | None = None, root: Path | None = None) -> list[dict]:
    """All records of one preset (or archive, :data:`ARCHIVES`) and world (optionally one method), by method and seed."""
    root = RESULTS_DIR if root is None else Path(root)
    base = root / record_set(preset) / _safe_name(world, "world")
    if not base.exists():
        return []
    pattern = f"{_safe_name(method, 'method')}/seed*.json" if method else "*/seed*.json"
    records = [read_record(p) for p in sorted(base.glob(pattern))]
    return sorted(records, key=lambda r: (r["method"], r["seed"]))


@dataclass(frozen=True)
class Summary:
    mean: float
    std: float
    n: int

    def __str__(self) -> str:
        return f"{self.mean:.3g} ± {self.std:.2g} (n={self.n})"


def summarise(values: Iterable[float]) -> Summary:
    """Mean and sample standard deviation (ddof=1; 0 for a single value)."""
    values = [float(v) for v in values]
    if not values:
        raise ValueError("nothing to summarise")
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return Summary(mean, std, n)


def format_summary(s: Summary, digits: int = 1, scale: float = 1.0) -> str:
    """``mean ± std`` at ``digits`` decimals; one seed has no spread to show, so its value stands alone
    (``summarise`` gives it a std of 0, which printed would read as a spread of 0)."""
    text = f"{scale * s.mean:.{digits}f}"
    return text if s.n == 1 else f"{text} ± {scale * s.std:.{digits}f}"


def summary_table(records: Iterable[Mapping[str, Any]], metrics: Iterable[str]) -> dict[str, dict[str, Summary]]:
    """``{method: {metric: Summary over seeds}}`` from records (or anything with ``method`` and ``metrics``)."""
    metrics = list(metrics)
    grouped: dict[str, list[Mapping[str, Any]]] = {}
    for record in records:
        grouped.setdefault(record["method"], []).append(record["metrics"])
    def cell(rows, metric):  # seeds where a metric is undefined (None) are left out, and counted in n
        values = [r[metric] for r in rows if r.get(metric) is not None]
        return summarise(values) if values else Summary(math.nan, math.nan, 0)

    return {method: {m: cell(rows, m) for m in metrics} for method, rows in grouped.items()}


def markdown_table(table: Mapping[str, Mapping[str, Summary]], labels: Mapping[str, str] | None = None,
                   scale: float = 1.0, digits: int = 1) -> str:
    """A markdown table of mean ± std (n seeds), one row per method; ``scale=100`` shows percentages."""
    if not table:
        return "_no records_"
    metrics = list(next(iter(table.values())))
    labels = labels or {}
    head = "| method | " + " | ".join(labels.get(m, m) for m in metrics) + " | seeds |"
    rule = "|---|" + "---|" * (len(metrics) + 1)
    rows = []
    for method, cells in table.items():
        values = " | ".join(
            format_summary(s, digits, scale) + ("" if s.n == n_max else f" (n={s.n})")
            if s.n else "n/a"
            for s, n_max in zip(cells.values(), [max(c.n for c in cells.values())] * len(cells))
        )
        rows.append(f"| {method} | {values} | {max(s.n for s in cells.values())} |")
    return "\n".join([head, rule, *rows])
