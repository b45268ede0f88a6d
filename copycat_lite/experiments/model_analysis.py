"""Table 4's rows for one MuJoCo-Image model: the continuous intervention metric and the probes.

Shared by the sweep, which analyses each model right after training it, where it trained
(:func:`analyse_run`, then :func:`keep_analysis_record` where the sweep runs), and by
``python -m copycat_lite analyse`` (:mod:`copycat_lite.experiments.analyses`), which analyses
kept (or retrained) weights. It does not build on the runner, so the runner can use it.
"""

from __future__ import annotations

import time
from dataclasses import asdict

from ..analysis.intervention import continuous_intervention_change, expert_residual_scale, reads_history
from ..analysis.probe import PROBE_HIDDEN, PROBE_MAX_ITER, probe_model
from ..data import HistoryBatches
from ..devices import describe
from ..methods import Method
from ..paths import model_path, repo_relative
from ..records import analysis_world, now_iso, read_record, record_path, write_record
from .worlds import World


def probe_metrics(model: Method, train_b: HistoryBatches, val_b: HistoryBatches, seed: int) -> dict:
    """The probe columns every analysis record shares (both Table 4 worlds), and what the probes read."""
    probes = probe_model(model, train_b, val_b, seed=seed)
    return {
        **{k: v for score in probes.values() for k, v in score.as_metrics(f"probe_{score.target}").items()},
        "probe_train_rows": probes["prev_action"].train_rows,
        "probe_val_rows": probes["prev_action"].val_rows,
        "feature_name": model.feature_name,
    }


def mujoco_analysis(model: Method, data, settings, seed: int, threshold: float | None = None) -> dict:
    """Table 4's rows for one MuJoCo-Image model: the continuous intervention metric and the probes."""
    train_demos, val_demos = data
    device = next(model.parameters()).device
    train_b = HistoryBatches(train_demos, settings.history_frames, device=device)
    val_b = HistoryBatches(val_demos, settings.history_frames, device=device)
    threshold = expert_residual_scale(train_demos) if threshold is None else threshold
    intervention = continuous_intervention_change(model, val_b, threshold)
    return {
        "reads_history": reads_history(model),
        "intervention_change_rate": intervention["change_rate"],
        "intervention_relative_change": intervention["relative_change"],
        "intervention_mean_change": intervention["mean_change"],
        "intervention_threshold": intervention["threshold"],
        "intervention_states": intervention["states"],
        **probe_metrics(model, train_b, val_b, seed),
    }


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


def mujoco_analysis_config(world: World, name: str, seed: int, threshold: float, current_code: bool,
                           record: dict | None, root=None) -> dict:
    """What a MuJoCo-Image analysis record says about how it was made (without the probe's settings)."""
    return {"mujoco": asdict(world.settings), "task": world.name, "device": describe(world.device),
            "precision": world.precision,
            "intervention": {"threshold": "median ||a_t - a_(t-1)|| of the expert, training split", "value": threshold},
            "model": {"weights": model_path(world.preset, world.record_world, name, seed).name,
                      "current_code": current_code, **training_provenance(record, world, name, seed, root)}}


def analyse_run(world: World, model: Method, data, seed: int) -> dict:
    """Table 4's rows for a model the sweep has just trained, on the worker that trained it.

    The sweep runs this for MuJoCo-Image runs so that their analyses do not depend on the
    kept weights surviving in the cache (they are lost with it, and training again costs
    the whole run); :func:`keep_analysis_record` writes the result where the sweep runs.
    """
    started, t0 = now_iso(), time.perf_counter()
    metrics = mujoco_analysis(model, data, world.settings, seed)
    return {"metrics": metrics, "started": started, "wall_s": time.perf_counter() - t0}


def keep_analysis_record(world: World, name: str, seed: int, analysis: dict, mean_return: float, command: str,
                         commit: str, root=None, overwrite: bool = False):
    """Write the analysis :func:`analyse_run` made, beside the run's training record (written first)."""
    record = training_record(world, name, seed, root)
    metrics = {**analysis["metrics"], "mean_return": mean_return}
    config = {**mujoco_analysis_config(world, name, seed, metrics["intervention_threshold"], True, record, root),
              "probe": probe_config(seed),
              "made_by": "the sweep, on the model it had just trained"}
    return write_record(world=analysis_world(world.record_world), method=name, preset=world.preset, seed=seed,
                        metrics=metrics, config=config, command=command, started=analysis["started"],
                        wall_s=analysis["wall_s"], overwrite=overwrite, commit=commit, root=root)
