"""The MuJoCo experts at run time: find, check and load one, act with it, evaluate it.

An expert is a TRPO agent that sees the simulator's state vector (the paper's, Sec. 5.1),
trained offline by :mod:`copycat_lite.experts.training` and committed under ``data/experts/``:

* ``<task>.zip`` - the policy, sb3's own ``save`` format (tens of KB);
* ``<task>.vecnormalize.pkl`` - the observation statistics the policy expects;
* ``<task>.json`` - how it was made (command, seed, steps, wall time, package
  versions, machine) and its measured return over at least 20 episodes.

``load_expert(task)`` refuses a missing or mismatched expert with one :class:`ExpertFileError`
that names the command that makes it (:func:`train_command`). A loaded :class:`Expert`'s
deterministic action is :func:`exact_mean_action`, the forward pass every demonstration set is
collected with: the same bits on any CPU. Importing this module imports numpy only; gymnasium,
stable-baselines3 and torch load when an expert is loaded. Taught in ``notebooks/03_mujoco_image.ipynb``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..paths import DATA_DIR, cache_dir, repo_relative
from ..presets import ALL_TASKS
from ..seeding import EXPERT_EVAL_SEED

EXPERTS_DIR = DATA_DIR / "experts"
# a training run longer than one machine's life (Humanoid) keeps its resumable state here, committed between
# sessions (`experts train TASK --work-dir data/experts/unfinished`), until it is published beside the others
UNFINISHED_DIR = EXPERTS_DIR / "unfinished"
EXPERT_FORMAT_VERSION = 1
# How a deterministic expert action is computed; every demonstration set's cache key names it.
# "exact-sum-1": the policy network's forward pass with every dot product summed exactly (below), the
# same bits on any CPU. Before it, sb3's own torch forward pass gave other bits on another CPU (its
# matrix products and tanh take AVX-512 or AVX2 paths), and a chaotic rollout diverged from there.
EXPERT_INFERENCE = "exact-sum-1"

# The TRPO seed of each committed expert (0 where not named). On HalfCheetah the seed decides the
# gait: seeds 0 (400k steps) and 1 (ended by hand after 200k) learned to run on their backs, a well-known
# local optimum of this task, while seed 2 runs upright (notebook 03; data/experts/archive/ keeps
# both, the first for the records made with it).
DEFAULT_SEEDS = {"HalfCheetah-v5": 2}


def default_seed(task: str) -> int:
    return DEFAULT_SEEDS.get(task, 0)


class ExpertFileError(FileNotFoundError):
    """A missing, corrupt or mismatched expert file."""


def train_command(task: str) -> str:
    """The command that makes ``task``'s expert: resuming the run kept in :data:`UNFINISHED_DIR`, if one is."""
    run = unfinished_run(task)
    if run is None:
        return f"python -m copycat_lite experts train {task}"
    return (f"python -m copycat_lite experts train {task} --work-dir {repo_relative(UNFINISHED_DIR)} --resume "
            f"(it has trained {run['num_timesteps']:,} of {run['total_timesteps']:,} steps)")


def run_dir(task: str, seed: int | None = None, root: Path | None = None) -> Path:
    """The folder a training run keeps its state in between evaluations, ``<root>/<task>-seed<seed>``:
    under the cache unless ``root`` is given (``--work-dir``); ``seed`` defaults to the task's."""
    root = cache_dir() / "experts" if root is None else Path(root)
    return root / f"{task}-seed{default_seed(task) if seed is None else seed}"


def unfinished_run(task: str, seed: int | None = None) -> dict | None:
    """The committed state of ``task``'s training run that spans sessions (``--work-dir data/experts/unfinished``),
    as its ``progress.json`` has it, with ``work_dir``; None if there is none."""
    work_dir = run_dir(task, seed, UNFINISHED_DIR)
    path = work_dir / "progress.json"
    if not path.exists():
        return None
    try:
        progress = json.loads(path.read_text())
        if not {"num_timesteps", "total_timesteps"} <= progress.keys():
            raise ValueError("no step counts")
    except (OSError, ValueError, AttributeError) as error:
        raise ExpertFileError(f"{path} is not a training run's progress ({error}): restore it with "
                              f"`git checkout -- {repo_relative(work_dir)}`, or remove that folder to start {task} anew")
    return {**progress, "work_dir": work_dir}


def experts_dir(root: Path | None = None) -> Path:
    """``root``, or :data:`EXPERTS_DIR` (read at call time) where it is None."""
    return EXPERTS_DIR if root is None else Path(root)


def expert_paths(task: str, root: Path | None = None) -> dict[str, Path]:
    root = experts_dir(root)
    return {"model": root / f"{task}.zip", "vecnormalize": root / f"{task}.vecnormalize.pkl", "info": root / f"{task}.json"}


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_task(task: str) -> str:
    """``task``, or a ValueError naming the MuJoCo tasks."""
    if task not in ALL_TASKS:
        raise ValueError(f"unknown MuJoCo task {task!r}; choose one of {', '.join(ALL_TASKS)}")
    return task


# -- the expert a collector or an analysis uses -------------------------------

@dataclass
class Expert:
    """A trained TRPO policy with its observation normalisation: state in, action out."""

    task: str
    model: Any  # sb3_contrib.TRPO
    normalizer: Any  # stable_baselines3 VecNormalize (evaluation mode)
    info: dict = field(default_factory=dict)
    _layers: list | None = field(default=None, init=False, repr=False, compare=False)

    def act(self, state: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The expert's action for one state vector (or a batch), clipped to the action bounds.

        The deterministic action is the policy's mean, computed by :func:`exact_mean_action`: the
        same bits on any x86-64 CPU (with the same C library), so a collection made again elsewhere
        is the same collection. A sampled action (``deterministic=False``, the ``stochastic_driver``
        variant) comes from sb3's own ``predict`` and its torch generator: not CPU-independent.
        """
        state = np.asarray(state, np.float32)
        batch = state.ndim == 2
        obs = self.normalizer.normalize_obs(state if batch else state[None])
        if deterministic:
            obs = np.asarray(obs, np.float32)
            action = np.stack([exact_mean_action(self.layers, row) for row in obs]) if len(obs) else (
                np.zeros((0, self.model.action_space.shape[0]), np.float32))
        else:
            action, _ = self.model.predict(obs, deterministic=False)
        space = self.model.action_space
        action = np.clip(action, space.low, space.high).astype(np.float32)
        return action if batch else action[0]

    @property
    def layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The policy network as (weight, bias) pairs in float64, read once from the sb3 model."""
        if self._layers is None:
            self._layers = policy_layers(self.model.policy, self.task)
        return self._layers

    @property
    def measured_return(self) -> tuple[float, float, int]:
        """(mean, std, episodes) of the recorded evaluation in the expert's JSON."""
        ev = self.info["evaluation"]
        return ev["mean_return"], ev["std_return"], ev["episodes"]


def policy_layers(policy: Any, task: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """An sb3 ``MlpPolicy``'s path from state to mean action, as (weight, bias) pairs in float64.

    The path is ``mlp_extractor.policy_net`` (Linear and Tanh, alternating) then ``action_net``
    (Linear): the deterministic action of a Gaussian policy. Anything else (another activation,
    a squashed or non-Gaussian policy, a features extractor that is not a flatten) is refused.
    """
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.torch_layers import FlattenExtractor

    modules = [*policy.mlp_extractor.policy_net, policy.action_net]
    kinds = ["Linear" if isinstance(m, torch.nn.Linear) else "Tanh" if isinstance(m, torch.nn.Tanh) else type(m).__name__
             for m in modules]
    expected = ["Linear", "Tanh"] * ((len(modules) - 1) // 2) + ["Linear"]
    if (kinds != expected or not isinstance(policy.action_dist, DiagGaussianDistribution) or policy.squash_output
            or not isinstance(policy.features_extractor, FlattenExtractor)):
        raise ExpertFileError(f"The expert for {task} is not a Gaussian MLP of Linear and Tanh layers ({' > '.join(kinds)}); "
                              f"its exact forward pass ({EXPERT_INFERENCE}) reads only that kind. Make one with: {train_command(task)}")
    return [(m.weight.detach().cpu().double().numpy(), m.bias.detach().cpu().double().numpy())
            for m in modules if isinstance(m, torch.nn.Linear)]


def exact_mean_action(layers: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray) -> np.ndarray:
    """The mean action of a Tanh MLP for one float32 observation, the same bits on every CPU.

    Weights and activations are float32 numbers, so each product is exact in float64 (24 + 24
    bits of mantissa fit in 53); ``math.fsum`` then rounds each neuron's sum of products and bias
    once, whatever the order; ``math.tanh`` is the C library's (glibc picks its variant by CPU
    feature, FMA or not, and every CPU with AVX2 has FMA); every layer's output is rounded to float32,
    as the torch network rounds it. No sum depends on vector width or summation order, the two things
    that made sb3's forward pass give other bits on another CPU. The result agrees with sb3's float32
    forward pass to about 1e-6. ``benchmarks/collection_digests.py`` checks a machine against the
    others recorded.
    """
    h = np.asarray(obs, np.float32).astype(np.float64)
    for k, (weight, bias) in enumerate(layers):
        products = weight * h  # exact
        z = [math.fsum((*row, b)) for row, b in zip(products, bias)]
        h = np.array([math.tanh(v) for v in z] if k < len(layers) - 1 else z, np.float64)
        h = h.astype(np.float32).astype(np.float64)
    return h.astype(np.float32)


def read_expert_info(task: str, root: Path | None = None) -> dict:
    """The JSON written next to an expert, validated; raises :class:`ExpertFileError`."""
    check_task(task)
    paths = expert_paths(task, root)
    remedy = f"Make it with: {train_command(task)}"
    missing = [str(p) for p in paths.values() if not p.exists()]
    if missing:
        raise ExpertFileError(f"No trained expert for {task}: missing {', '.join(missing)}. {remedy}")
    try:
        info = json.loads(paths["info"].read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ExpertFileError(f"{paths['info']} is not valid JSON ({err}). {remedy}") from None
    problems = []
    if not isinstance(info, dict):
        raise ExpertFileError(f"{paths['info']} does not hold a JSON object. {remedy}")
    if info.get("format_version") != EXPERT_FORMAT_VERSION:
        problems.append(f"format_version is {info.get('format_version')!r}, this package reads {EXPERT_FORMAT_VERSION}")
    if not isinstance(info.get("evaluation"), dict):
        problems.append("it has no recorded evaluation (training was interrupted before the final evaluation)")
    if info.get("task") != task:
        problems.append(f"it was trained on {info.get('task')!r}, not {task!r}")
    for kind in ("model", "vecnormalize"):
        want = info.get("files", {}).get(kind, {}).get("sha256")
        if want != file_digest(paths[kind]):
            problems.append(f"{paths[kind].name} does not match the sha256 recorded in {paths['info'].name}")
    if problems:
        raise ExpertFileError(f"Expert for {task} in {paths['info'].parent} is mismatched: {'; '.join(problems)}. {remedy}")
    return info


def load_expert(task: str, root: Path | None = None) -> Expert:
    """Load the committed TRPO expert of ``task`` (sb3's own ``load``), after checking its files."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from ..worlds.mujoco_log import make_state_env

    info = read_expert_info(task, root)
    paths = expert_paths(task, root)
    remedy = f"Make it again with: {train_command(task)}"
    venv = DummyVecEnv([lambda: make_state_env(task)])
    try:
        model = TRPO.load(paths["model"], device="cpu")
        normalizer = VecNormalize.load(str(paths["vecnormalize"]), venv)
    except Exception as err:  # sb3 raises many kinds here (zip, pickle, space mismatch)
        raise ExpertFileError(f"Could not load the expert for {task} ({type(err).__name__}: {err}). {remedy}") from None
    finally:
        venv.close()
    normalizer.training = False
    normalizer.norm_reward = False
    if model.observation_space.shape != venv.observation_space.shape or model.action_space.shape != venv.action_space.shape:
        raise ExpertFileError(
            f"Expert for {task} expects observations {model.observation_space.shape} and actions "
            f"{model.action_space.shape}, but {task} has {venv.observation_space.shape} and {venv.action_space.shape}. {remedy}"
        )
    return Expert(task=task, model=model, normalizer=normalizer, info=info)


# The planar tasks' torso pitch is qpos[2] (the "rooty" hinge). Hopper and Walker2d end an episode
# once the torso tilts too far, but HalfCheetah never ends early, and TRPO often finds a gait on its
# back there (a known local optimum): how much of the time the torso is upright says which gait an
# expert learned, where the return alone does not.
PITCH_QPOS_INDEX = {"Hopper-v5": 2, "Walker2d-v5": 2, "HalfCheetah-v5": 2}


def is_upright(pitch: np.ndarray | float) -> np.ndarray:
    """True where a torso pitch (radians, any number of turns) is within a quarter turn of level."""
    wrapped = (np.asarray(pitch, np.float64) + np.pi) % (2 * np.pi) - np.pi
    return np.abs(wrapped) < np.pi / 2


def evaluate_expert(expert: Expert, episodes: int, seed: int = EXPERT_EVAL_SEED, deterministic: bool = True,
                    progress: bool = True) -> dict[str, list]:
    """Run ``expert`` on the state env for ``episodes`` episodes (env seeds ``seed, seed+1, ...``).

    For the planar tasks the result also holds ``upright_share``: per episode, the share of
    steps whose torso is within a quarter turn of level (see :func:`is_upright`).
    """
    from tqdm.auto import tqdm

    from ..worlds.mujoco_log import make_state_env

    env = make_state_env(expert.task)
    pitch_index = PITCH_QPOS_INDEX.get(expert.task)
    returns, lengths, upright = [], [], []
    for k in tqdm(range(episodes), desc=f"evaluating {expert.task} expert", disable=not progress):
        state, _ = env.reset(seed=seed + k)
        total, steps, done, pitches = 0.0, 0, False, []
        while not done:
            state, reward, terminated, truncated, _ = env.step(expert.act(state, deterministic))
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
            if pitch_index is not None:
                pitches.append(float(env.unwrapped.data.qpos[pitch_index]))
        returns.append(total)
        lengths.append(steps)
        if pitch_index is not None:
            upright.append(float(is_upright(np.asarray(pitches)).mean()))
    env.close()
    result = {"returns": returns, "lengths": lengths, "seeds": [seed + k for k in range(episodes)]}
    if pitch_index is not None:
        result["upright_share"] = upright
    return result


def expert_table(tasks=ALL_TASKS, root: Path | None = None) -> list[dict]:
    """One row per task with a committed expert: measured return and how it was made."""
    rows = []
    for task in tasks:
        try:
            info = read_expert_info(task, root)
        except ExpertFileError:
            continue
        ev, prov = info["evaluation"], info["provenance"]
        rows.append({
            "task": task,
            "return_mean": ev["mean_return"],
            "return_std": ev["std_return"],
            "episodes": ev["episodes"],
            "mean_length": ev["mean_length"],
            "best_step": info["selection"]["best_step"],
            "steps_trained": info["selection"]["steps_trained"],
            "train_wall_s": prov["train_wall_s"],
            "upright_share": ev.get("upright_share"),  # None for non-planar tasks and experts published before it was measured
        })
    return rows
