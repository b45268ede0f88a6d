"""The MuJoCo experts: TRPO agents on the full state (the paper's expert) that drive MuJoCo-Image.

* :mod:`.policy` - what a run or a collection needs at run time: find, check and load an
  expert from ``data/experts/``, act with it (the exact forward pass every demonstration set
  is collected with), evaluate it; the message naming the command that makes a missing one.
* :mod:`.training` - offline: TRPO training (:class:`TrainingSettings`), publishing the
  chosen checkpoint, finalizing a stopped run (``python -m copycat_lite experts finalize``).

Importing this package imports numpy only: gymnasium, stable-baselines3, sb3-contrib,
torch and MuJoCo load when an expert is loaded or trained. A test that replaces one of
these names (``monkeypatch``) replaces it in the module that defines it, e.g.
``copycat_lite.experts.policy.EXPERTS_DIR``: the functions read it there.
"""

from .policy import (
    DEFAULT_SEEDS,
    EXPERT_FORMAT_VERSION,
    EXPERT_INFERENCE,
    EXPERTS_DIR,
    PITCH_QPOS_INDEX,
    UNFINISHED_DIR,
    Expert,
    ExpertFileError,
    check_task,
    default_seed,
    evaluate_expert,
    exact_mean_action,
    expert_paths,
    expert_table,
    experts_dir,
    file_digest,
    is_upright,
    load_expert,
    policy_layers,
    read_expert_info,
    run_dir,
    train_command,
    unfinished_run,
)
from .training import (
    DEFAULT_STEPS,
    MIN_EVAL_EPISODES,
    PACKAGES,
    ZOO_MUJOCO_TRPO,
    TrainingRun,
    TrainingSettings,
    add_upright_share,
    finalize_expert,
    package_versions,
    publish_expert,
    train_expert,
)

__all__ = [
    "DEFAULT_SEEDS", "EXPERT_FORMAT_VERSION", "EXPERT_INFERENCE", "EXPERTS_DIR", "PITCH_QPOS_INDEX", "UNFINISHED_DIR",
    "Expert", "ExpertFileError", "check_task", "default_seed", "evaluate_expert", "exact_mean_action", "expert_paths",
    "expert_table", "experts_dir", "file_digest", "is_upright", "load_expert", "policy_layers", "read_expert_info",
    "run_dir", "train_command", "unfinished_run",
    "DEFAULT_STEPS", "MIN_EVAL_EPISODES", "PACKAGES", "ZOO_MUJOCO_TRPO", "TrainingRun", "TrainingSettings",
    "add_upright_share", "finalize_expert", "package_versions", "publish_expert", "train_expert",
]
