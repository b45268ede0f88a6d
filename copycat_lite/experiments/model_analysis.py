"""The analysis record of one trained model: its world's analyses, and what the record says of its model.

Every world analyses a model one way, :meth:`~copycat_lite.experiments.worlds.World.analysis_metrics`
(Table 4's rows; the toy adds Grad-CAM on the lead car). Two callers make records of it: the
sweep, which analyses each model right after training it, where it trained, for a world that
asks for it (``World.analyse_after_training``; :func:`analyse_run`, then :func:`keep_analysis_record`
where the sweep runs), and ``python -m copycat_lite analyse``
(:mod:`copycat_lite.experiments.analyses`), which analyses kept (or retrained) weights. It does
not build on the runner, so the runner can use it.
"""

from __future__ import annotations

import time

from ..analysis.probe import PROBE_HIDDEN, PROBE_MAX_ITER
from ..methods import Method
from ..paths import model_path, repo_relative
from ..records import analysis_world, now_iso, read_record, record_path, write_record
from .worlds import World


# -- the records ------------------------------------------------------------------

def training_record(world: World, method: str, seed: int, root=None) -> dict | None:
    path = record_path(world.preset, world.record_world, method, seed, root)
    return read_record(path) if path.exists() else None


def training_provenance(record: dict | None, world: World, method: str, seed: int, root=None) -> dict:
    """Where the model's training record is, and the command and commit that made it."""
    if record is None:
        return {"training_record": None}
    path = record_path(world.preset, world.record_world, method, seed, root)
    return {"training_record": repo_relative(path),
            "training_command": record["provenance"]["command"],
            "training_git_commit": record["provenance"]["git_commit"]}


def probe_config(seed: int) -> dict:
    """The probe's settings, as every analysis record names them."""
    return {"hidden": PROBE_HIDDEN, "max_iter": PROBE_MAX_ITER, "seed": seed}


def analysis_config(world: World, name: str, seed: int, metrics: dict, current_code: bool, record: dict | None,
                    root=None) -> dict:
    """What an analysis record says about how it was made: the world's part
    (:meth:`~copycat_lite.experiments.worlds.World.analysis_config`) and the probe's settings."""
    model = training_provenance(record, world, name, seed, root)
    weights = model_path(world.preset, world.record_world, name, seed).name
    return {**world.analysis_config(metrics, model, weights, current_code), "probe": probe_config(seed)}


def analyse_run(world: World, model: Method, data, seed: int) -> dict:
    """The world's analyses of a model the sweep has just trained, on the worker that trained it.

    The sweep runs this for the worlds that ask for it (``World.analyse_after_training``:
    MuJoCo-Image) so that their analyses do not depend on the kept weights surviving in the
    cache (they are lost with it, and training again costs the whole run);
    :func:`keep_analysis_record` writes the result where the sweep runs.
    """
    started, t0 = now_iso(), time.perf_counter()
    metrics = world.analysis_metrics(model, data, seed)
    return {"metrics": metrics, "started": started, "wall_s": time.perf_counter() - t0}


def keep_analysis_record(world: World, name: str, seed: int, analysis: dict, mean_return: float, command: str,
                         commit: str, root=None, overwrite: bool = False):
    """Write the analysis :func:`analyse_run` made, beside the run's training record (written first)."""
    record = training_record(world, name, seed, root)
    metrics = {**analysis["metrics"], "mean_return": mean_return}
    config = {**analysis_config(world, name, seed, metrics, True, record, root),
              "made_by": "the sweep, on the model it had just trained"}
    return write_record(world=analysis_world(world.record_world), method=name, preset=world.preset, seed=seed,
                        metrics=metrics, config=config, command=command, started=analysis["started"],
                        wall_s=analysis["wall_s"], overwrite=overwrite, commit=commit, root=root)
