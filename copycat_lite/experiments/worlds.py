"""World specs: everything the one runner needs to know about a world, and nothing else.

A :class:`World` names its record folder, holds a preset's settings for it (possibly
changed by a variant), and says how to make its environment, its demonstrations, its
batches, its expert's action (for DAgger), its methods (the action bounds included),
and which metrics an evaluation adds. :func:`make_world` builds one by name:

* ``toy`` - the copycat driving world (:mod:`copycat_lite.worlds.toy`), its scripted
  expert, NoCrash outcomes, the cruise-speed error and the paper's intervention metric;
* a MuJoCo task (``Hopper-v5``, ...) - MuJoCo-Image (:mod:`copycat_lite.worlds.mujoco_image`),
  the TRPO expert on state, returns.

Choices where the paper is silent or implausible (written here once, used everywhere):

* **Learning rate.** The paper's MuJoCo table gives Adam an initial LR of 0.1 (its
  CARLA table: 2e-4). Adam's steps are about LR in size whatever the gradient's scale,
  so 0.1 moves every weight by about 0.1 per step. Measured (lite, Hopper, BCSO, seed
  0, 500 iterations): validation MSE 0.365 at LR 0.1, which is the action variance
  (0.36): a constant policy; 0.073 at 1e-3. ``lite`` uses 1e-3, ``paper`` the paper's
  CARLA value 2e-4 (see ``presets.py``).
* **Evaluation.** Episodes on env seeds ``EVAL_SEED, EVAL_SEED + 1, ...`` (100000, ...;
  the demonstrations use ``0, 1, ...``; :mod:`copycat_lite.seeding` names every range).
  At t = 0 the history repeats ``o_0``, exactly as the demonstrations start
  (``o_{-1} = o_0``), and frames come from the same renderer, camera and size as the
  demonstrations. The policy's action is clipped to the world's action bounds, as the
  expert's labels were. On the toy world the expert drives the first ``takeover_step``
  steps and the learner takes over a moving car. MuJoCo episodes run at most the
  task's 1000 steps; the return is the sum of the task's rewards.
* **Augmentation.** Random shifts of up to ``shift_pad`` pixels on training frames
  (:mod:`copycat_lite.augment`), the same for every method; never at evaluation.
* **Splits.** The toy world validates on its last ``val_episodes`` whole episodes;
  MuJoCo-Image on the last ``val_fraction`` of each task's transitions (HalfCheetah's
  1k transitions are one episode).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from ..data import Demonstrations, HistoryBatches
from ..devices import prepare_model, resolve_device, resolve_precision
from ..evaluate import Evaluation, rollout_policy
from ..methods import KNOWN_METHODS, Method, make_method
from ..presets import ALL_TASKS, MujocoSettings, ToySettings, get_preset, preset_name
from ..seeding import DAGGER_ENV_SEED, DEMO_SEED, EVAL_SEED
from ..worlds.toy import CONDITIONS, DENSITIES, HELDOUT_CONDITIONS, HOLD_BRAKE_BELOW

TOY = "toy"
WORLD_NAMES = (TOY,) + ALL_TASKS


class UnknownWorldError(ValueError):
    """A world name that is neither ``toy`` nor a MuJoCo-Image task."""


@dataclass(frozen=True)
class World:
    """A world of one preset: what the runner asks of it. Subclasses fill in the world's parts."""

    name: str  # the world's own name: "toy", "Hopper-v5"
    preset: str
    settings: Any  # ToySettings or MujocoSettings (with a variant's overrides applied)
    overrides: tuple[tuple[str, Any], ...] = ()  # a variant's changed settings, sorted by key
    # the machine's choice of precision (``sweep --precision``), in place of ``settings.precision``: like the
    # device it is not a variant, so a grid begun in fp32 can be finished in fp32 on a CPU whose ``auto`` is bf16
    machine_precision: str | None = None

    settings_key: ClassVar[str]  # the record config's key of the settings ("toy", "mujoco")
    # settings a variant may not change: they name the grid, size the machine, or only feed a notebook
    fixed_settings: ClassVar[tuple[str, ...]] = ("name", "seeds", "workers", "device", "curve_budgets")
    # settings that change the demonstrations or their split: a variant of these is validated on other rows
    demonstration_settings: ClassVar[tuple[str, ...]] = ()

    # -- naming ---------------------------------------------------------------
    @property
    def record_world(self) -> str:
        """Where records, checkpoints and weights go: the world's name, or ``name+k1=v1,k2=v2`` for a variant."""
        return variant_world(self.name, dict(self.overrides))

    @property
    def takeover_step(self) -> int:
        return 0

    @property
    def device(self):
        """The torch device runs use on this machine (``settings.device`` resolved: ``auto`` -> CUDA if present)."""
        return resolve_device(self.settings.device)

    @property
    def precision_choice(self) -> str:
        """The precision asked for: the machine's choice (``sweep --precision``) if any, else ``settings.precision``."""
        return self.machine_precision or self.settings.precision

    @property
    def precision(self) -> str:
        """``fp32`` or ``bf16`` on this machine (:attr:`precision_choice` resolved for :attr:`device`)."""
        return resolve_precision(self.precision_choice, self.device)

    def with_settings(self, **changes) -> "World":
        """The same world with some settings changed, for live experiments in a notebook.

        Its record folder does not say what changed: anything recorded goes through
        :func:`make_world` with ``overrides``, which names a variant's folder after them.
        """
        return replace(self, settings=replace(self.settings, **changes))

    # -- data -----------------------------------------------------------------
    def demonstrations(self, progress: bool = True, verbose: bool = True) -> tuple[Demonstrations, Demonstrations]:
        """The preset's (train, validation) demonstrations, from the cache (collected once)."""
        raise NotImplementedError

    def batches(self, demos: Demonstrations) -> HistoryBatches:
        """Batches of the rows a learner trains (and is validated) on."""
        return HistoryBatches(demos, self.settings.history_frames, device=self.device,
                              first_timestep=self.takeover_step)

    def prepare_data(self, progress: bool = True) -> None:
        """Collect (or find) everything a run needs, once, before any worker starts."""
        self.demonstrations(progress=progress, verbose=progress)

    # -- the environment ----------------------------------------------------------
    def make_env(self):
        raise NotImplementedError

    def expert_action(self, env, info: dict) -> np.ndarray:
        """The expert's action in the env's current state (DAgger's query)."""
        raise NotImplementedError

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def build_method(self, name: str, action_dim: int | None = None) -> Method:
        """Method ``name`` at the preset's sizes and backbone, on :attr:`device`, clipping to the world's bounds."""
        low, high = self.action_bounds()
        s = self.settings
        sizes = dict(history_frames=s.history_frames, action_dim=len(low) if action_dim is None else action_dim,
                     image_size=s.image_size, feature_dim=s.feature_dim, backbone=s.backbone,
                     head_hidden=s.head_hidden)
        if name == "DAgger":
            sizes.update(rounds=s.dagger_rounds, query_budget=s.dagger_queries)
        model = make_method(name, **sizes).set_action_bounds(low, high).to(self.device)
        return prepare_model(model, self.precision)

    # -- evaluation ---------------------------------------------------------------
    record_info: ClassVar[tuple[str, ...]] = ()  # info entries an evaluation traces per step
    outcomes: ClassVar[tuple[str, ...]] = ()  # how the world's episodes can end

    def eval_seeds(self, episodes: int | None = None) -> list[int]:
        """The env seeds of the evaluation's episodes (``episodes``, else the preset's count)."""
        return [EVAL_SEED + i for i in range(self.settings.eval_episodes if episodes is None else episodes)]

    def evaluate(self, policy, episodes: int | None = None, keep_frames: bool = False, progress: bool = True,
                 desc: str = "evaluating", make_env=None) -> Evaluation:
        """``episodes`` closed-loop episodes of ``policy`` (a method's ``act``; ``None``: the expert drives).

        ``make_env``: another env factory than :meth:`make_env` (a toy world's held-out condition).
        """
        return rollout_policy(policy, make_env or self.make_env, seeds=self.eval_seeds(episodes),
                              history_frames=self.settings.history_frames, keep_frames=keep_frames,
                              progress=progress, desc=desc, takeover_step=self.takeover_step,
                              record_info=self.record_info, outcomes=self.outcomes)

    def evaluation_metrics(self, model: Method, evaluation: Evaluation,
                           data: tuple[Demonstrations, Demonstrations]) -> dict:
        """The world's own metrics of a trained model (beside the runner's training metrics)."""
        raise NotImplementedError

    def headline_metrics(self, evaluation: Evaluation) -> dict:
        """The few numbers a learning curve plots for one evaluation (the world's table's)."""
        raise NotImplementedError

    # -- records ----------------------------------------------------------------
    def record_config(self) -> dict:
        return {self.settings_key: asdict(self.settings), "overrides": dict(self.overrides),
                "demo_seed": DEMO_SEED, "eval_seed": EVAL_SEED, "dagger_env_seed": DAGGER_ENV_SEED}

    def sweep_command(self, methods=(), seeds=(), extra: str = "") -> str:
        """The command that makes this world's runs (a variant's ``--set`` included)."""
        parts = ["python -m copycat_lite sweep", f"--preset {self.preset}", f"--worlds {self.name}"]
        if methods:
            parts.append("--methods " + " ".join(methods))
        if seeds:
            parts.append("--seeds " + " ".join(map(str, seeds)))
        if self.overrides:
            parts.append("--set " + " ".join(f"{k}={v}" for k, v in self.overrides))
        if self.machine_precision:
            parts.append(f"--precision {self.machine_precision}")
        return " ".join(parts + ([extra] if extra else []))

    def fingerprint(self) -> dict:
        """What shapes a trained model besides the code (part of the model cache's key; the device is not)."""
        # the learning curve's budgets only choose which of a run's weights get evaluated too
        # eval_epochs acts only through the eval_every it sets, which is here
        return {"world": self.name, "settings": {k: v for k, v in asdict(self.settings).items()
                                                 if k not in ("device", "curve_budgets", "eval_epochs")}}

    # -- variants -----------------------------------------------------------------
    @classmethod
    def preset_settings(cls, preset: str | None, name: str | None = None) -> Any:
        """The preset's own settings for world ``name`` of this kind (before any variant)."""
        raise NotImplementedError

    @classmethod
    def tunable_settings(cls, base) -> dict[str, Any]:
        """The settings a variant may change, with the preset's value of each (its type is the value's type)."""
        return {f.name: getattr(base, f.name) for f in fields(base) if f.name not in cls.fixed_settings}


# -- the toy world -----------------------------------------------------------------

@dataclass(frozen=True)
class ToyWorld(World):
    settings_key: ClassVar[str] = "toy"

    @classmethod
    def preset_settings(cls, preset: str | None, name: str | None = None) -> ToySettings:
        return get_preset(preset).toy
    demonstration_settings: ClassVar[tuple[str, ...]] = ("image_size", "train_episodes", "val_episodes")
    record_info: ClassVar[tuple[str, ...]] = ("speed", "gap", "lead_speed", "closing_speed", "dense", "red_light",
                                              "red_lights_met", "red_lights_run")
    outcomes: ClassVar[tuple[str, ...]] = ("success", "collision", "timeout", "red_light")

    @property
    def takeover_step(self) -> int:
        return self.settings.takeover_step

    def demonstrations(self, progress: bool = True, verbose: bool = True):
        from ..data.collect import toy_demonstrations

        return toy_demonstrations(self.settings, progress=progress, verbose=verbose)

    def make_env(self, condition: str = "training", traffic: str = "mixed"):
        """The toy env of a NoCrash condition (:data:`CONDITIONS`) and traffic (``mixed``: drawn per episode)."""
        from ..worlds.toy import CopycatDrivingEnv

        if condition not in CONDITIONS:
            raise ValueError(f"unknown condition {condition!r}; the conditions are: {', '.join(CONDITIONS)}")
        return CopycatDrivingEnv(image_size=self.settings.image_size, traffic=traffic, **CONDITIONS[condition])

    def evaluate_condition(self, policy, condition: str, episodes: int | None = None, traffic: str = "mixed",
                           keep_frames: bool = False, progress: bool = True) -> Evaluation:
        """Like :meth:`evaluate`, in a held-out condition: the same evaluation seeds, so the same routes and traffic."""
        episodes = self.settings.heldout_episodes if episodes is None else episodes
        return self.evaluate(policy, episodes, keep_frames, progress, desc=f"evaluating ({condition})",
                             make_env=lambda: self.make_env(condition, traffic))

    def expert_action(self, env, info: dict) -> np.ndarray:
        from ..methods.dagger import expert_from_info

        return expert_from_info(env, info)

    def action_bounds(self):
        return np.array([-1.0], np.float32), np.array([1.0], np.float32)

    def headline_metrics(self, evaluation: Evaluation) -> dict:
        return {"success_rate": evaluation.rates()["success"], "mean_return": evaluation.mean_return()}

    def evaluation_metrics(self, model, evaluation, data) -> dict:
        """NoCrash's grid: outcome rates per condition and traffic, red lights obeyed, the copycat's signatures."""
        from ..analysis.intervention import toy_intervention_change
        from ..analysis.memory import has_memory, memory_ablation_metrics

        val_demos = data[1]
        val_batches = self.batches(val_demos)
        intervention = toy_intervention_change(model, val_batches, val_demos.state["speed"])
        metrics = {
            **{f"{k}_rate": v for k, v in evaluation.rates().items()},
            **rates_by_traffic(evaluation),
            "mean_return": evaluation.mean_return(),
            "stalled_share": stalled_share(evaluation, self.takeover_step),
            "red_light_compliance": red_light_compliance(evaluation),
            "eval_episodes": len(evaluation.rollouts),
            "intervention_change_rate": intervention["change_rate"],
            "intervention_eligible_states": intervention["eligible_states"],
        }
        for condition in HELDOUT_CONDITIONS if self.settings.heldout_episodes else ():
            held = self.evaluate_condition(model.act, condition, progress=False)
            metrics.update({f"{condition}_{k}_rate": v for k, v in held.rates().items()})
            metrics.update({f"{condition}_{k}": v for k, v in rates_by_traffic(held).items()})
        metrics["heldout_episodes"] = self.settings.heldout_episodes
        if has_memory(model):  # OURS: does its policy use m_t? (the same evaluation seeds, m_t taken away)
            metrics.update(memory_ablation_metrics(self, model, val_batches))
        return metrics

    def fingerprint(self) -> dict:
        from ..worlds.toy import world_constants

        return {**super().fingerprint(), "world_constants": world_constants()}


def red_light_compliance(evaluation: Evaluation) -> float | None:
    """The share of red lights met that the car stopped at (None when no episode met one)."""
    met = sum(float(r.info_traces["red_lights_met"][-1]) for r in evaluation.rollouts)
    run = sum(float(r.info_traces["red_lights_run"][-1]) for r in evaluation.rollouts)
    return 1.0 - run / met if met else None


def stalled_share(evaluation: Evaluation, takeover_step: int) -> float:
    """The copycat's signature: the share of steps after takeover where the car stands while the expert would drive.

    "Stands": speed below the expert's own hold-brake speed. "Would drive": the expert's
    action in that very state is throttle (the lead has driven off). Mean over episodes.
    """
    shares = []
    for roll in evaluation.rollouts:
        speed = roll.info_traces["speed"][:-1][takeover_step:]
        wants = roll.expert_actions[takeover_step:, 0] > 0
        if len(speed):
            shares.append(float(np.mean((speed < HOLD_BRAKE_BELOW) & wants)))
    return float(np.mean(shares)) if shares else 0.0


def collisions_after_braking(evaluation: Evaluation, window: int = 20, drop: float = 0.1) -> tuple[int, int]:
    """(collisions, those within ``window`` steps of the lead car braking): its speed fell by more than ``drop``.

    BCSO's failure in one number: a driver without motion cannot tell a braking lead car from one driving on.
    """
    collisions = [r for r in evaluation.rollouts if r.outcome == "collision"]
    braked = sum(bool(r.info_traces["lead_speed"][-window:].max() - r.info_traces["lead_speed"][-1] > drop)
                 for r in collisions)
    return len(collisions), braked


def rates_by_traffic(evaluation: Evaluation) -> dict[str, float]:
    """The outcome rates of the regular and the dense episodes of a mixed evaluation (None for a density not drawn)."""
    found = {}
    for traffic in DENSITIES:
        dense = float(traffic == "dense")
        part = Evaluation([r for r in evaluation.rollouts if r.info_traces["dense"][0] == dense], evaluation.outcomes)
        found.update({f"{traffic}_{k}_rate": (v if part.rollouts else None) for k, v in part.rates().items()})
    return found


# -- MuJoCo-Image ------------------------------------------------------------------

@lru_cache(maxsize=None)
def _expert(task: str):
    from ..experts.policy import load_expert

    return load_expert(task)


@lru_cache(maxsize=None)
def _task_action_bounds(task: str) -> tuple[np.ndarray, np.ndarray]:
    import gymnasium as gym

    env = gym.make(task)
    space = env.action_space
    env.close()
    return space.low.astype(np.float32), space.high.astype(np.float32)


# Policies that see nothing, the floor a return is read against (MujocoWorld.reference_returns)
REFERENCE_POLICIES = ("zero", "uniform")


@dataclass(frozen=True)
class MujocoWorld(World):
    settings_key: ClassVar[str] = "mujoco"

    @classmethod
    def preset_settings(cls, preset: str | None, name: str | None = None) -> MujocoSettings:
        """The preset's settings, as task ``name`` trains with them (its validation interval; ``for_task``)."""
        settings = get_preset(preset).mujoco
        return settings if name is None else settings.for_task(name)
    # eval_epochs is applied once, to the preset's settings of a task: a variant changes eval_every itself
    fixed_settings: ClassVar[tuple[str, ...]] = ("name", "tasks", "seeds", "workers", "device", "demo_transitions",
                                                 "expert_eval_episodes", "rollout_steps", "curve_budgets",
                                                 "eval_epochs")
    demonstration_settings: ClassVar[tuple[str, ...]] = ("image_size", "deterministic_expert", "stochastic_driver",
                                                         "driver_noise", "demo_episode_steps", "demo_seed",
                                                         "val_fraction")

    @property
    def task(self) -> str:
        return self.name

    def demonstrations(self, progress: bool = True, verbose: bool = True):
        """The preset's (train, validation) demonstrations of the task: the last ``val_fraction`` validate."""
        from ..data.collect import mujoco_demonstrations

        demos = mujoco_demonstrations(self.task, self.settings, progress=progress, verbose=verbose)
        return demos.split_transitions(self.settings.val_fraction)

    def prepare_data(self, progress: bool = True) -> None:
        _expert(self.task)  # a missing expert is one clear error before anything starts
        super().prepare_data(progress)

    def make_env(self, frames: bool = True):
        """The environment evaluation runs in: the demonstrations' renderer, camera and frame size
        (``frames=False``: the same env on the state alone, no renderer).

        ``settings.eval_max_steps`` shortens episodes (``smoke`` only, to keep CI fast).
        """
        from ..worlds.mujoco_image import MujocoImageEnv

        limit = {} if self.settings.eval_max_steps is None else {"max_episode_steps": self.settings.eval_max_steps}
        return MujocoImageEnv(self.task, image_size=self.settings.image_size, frames=frames, **limit)

    def reference_returns(self, episodes: int | None = None) -> dict[str, dict]:
        """What a return means on this task: the returns of two policies that see nothing.

        ``zero`` always acts 0 (on Ant and Humanoid standing still earns the healthy reward of
        every step it stays up), ``uniform`` draws every action uniformly within the bounds, from a
        generator seeded by the episode's seed. The episodes are :meth:`evaluate`'s own (the same
        env, evaluation seeds and episode cap; tested), on the state alone, since neither policy
        reads a frame. A trained policy below ``zero`` has learned less than standing still.
        """
        env = self.make_env(frames=False)
        low, high = env.action_space.low, env.action_space.high
        zero = np.zeros_like(low)
        references = {}
        for name in REFERENCE_POLICIES:
            returns, lengths = [], []
            for seed in self.eval_seeds(episodes):
                env.reset(seed=seed)
                rng = np.random.default_rng(seed)
                total, steps, done = 0.0, 0, False
                while not done:
                    action = zero if name == "zero" else rng.uniform(low, high).astype(np.float32)
                    _, reward, terminated, truncated, _ = env.step(action)
                    total, steps, done = total + reward, steps + 1, terminated or truncated
                returns.append(total)
                lengths.append(steps)
            # the std over episodes, as a run's record has it (std_return)
            references[name] = {"mean": float(np.mean(returns)), "std": float(np.std(returns)), "returns": returns,
                                "lengths": lengths}
        env.close()
        return references

    def expert_action(self, env, info: dict) -> np.ndarray:
        return _expert(self.task).act(info["state"], deterministic=True)

    def action_bounds(self):
        return _task_action_bounds(self.task)

    def headline_metrics(self, evaluation: Evaluation) -> dict:
        returns = np.array([r.total_reward for r in evaluation.rollouts])
        return {"mean_return": float(returns.mean()), "std_return": float(returns.std())}

    def evaluation_metrics(self, model, evaluation, data) -> dict:
        returns = np.array([r.total_reward for r in evaluation.rollouts])
        return {
            **self.headline_metrics(evaluation),
            "episode_returns": [round(float(r), 2) for r in returns],
            "episode_lengths": [r.steps for r in evaluation.rollouts],
            "eval_episodes": len(evaluation.rollouts),
        }

    def expert_identity(self) -> dict:
        """Which expert made this world's demonstrations: its policy file's sha256, measured return, and how
        its actions were computed (``inference``, :data:`~copycat_lite.experts.policy.EXPERT_INFERENCE`)."""
        from ..experts.policy import EXPERT_INFERENCE, read_expert_info

        info = read_expert_info(self.task)
        evaluation = info["evaluation"]
        return {"model_sha256": info["files"]["model"]["sha256"], "mean_return": evaluation["mean_return"],
                "upright_share": evaluation.get("upright_share"), "inference": EXPERT_INFERENCE}

    def fingerprint(self) -> dict:
        # the demonstrations come from the committed expert, driven by its exact forward pass: a model trained on
        # another expert's, or on actions computed another way, is another model
        identity = self.expert_identity()
        return {**super().fingerprint(), "expert_sha256": identity["model_sha256"], "expert_inference": identity["inference"]}

    def record_config(self) -> dict:
        return {**super().record_config(), "task": self.task, "demo_seed": self.settings.demo_seed,
                "expert": self.expert_identity()}


# -- building worlds, and variants of them ---------------------------------------------

def world_class(name: str) -> type[World]:
    if name == TOY:
        return ToyWorld
    if name in ALL_TASKS:
        return MujocoWorld
    raise UnknownWorldError(f"unknown world {name!r}; the worlds are: {', '.join(WORLD_NAMES)}")


def make_world(name: str, preset: str | None = None, overrides: dict | None = None,
               device: str | None = None, precision: str | None = None) -> World:
    """World ``name`` of ``preset`` (default ``$COPYCAT_PRESET``, else lite), optionally a variant of it.

    ``overrides`` (``{"iterations": 12000}``; see :func:`parse_overrides`) must change
    a setting the world lets a variant change; one :class:`ValueError` otherwise.
    ``device`` (``auto``, ``cpu``, ``cuda``, ...) replaces the preset's; it is the machine's
    choice, not a variant, so it never names a record folder. ``precision`` (``auto``, ``fp32``,
    ``bf16``) is the machine's choice in the same way: it replaces the preset's ``auto`` for
    these runs, every record names the precision it ran in, and the folder stays the grid's.
    """
    cls = world_class(name)
    preset = preset_name(preset)
    base = cls.preset_settings(preset, name)
    overrides = dict(overrides or {})
    tunable = cls.tunable_settings(base)
    bad = [k for k in overrides if k not in tunable]
    if bad:
        raise ValueError(f"{', '.join(bad)}: not a setting a variant of {name} may change; "
                         f"those are {', '.join(tunable)}")
    unchanged = [f"{k}={v}" for k, v in overrides.items() if getattr(base, k) == v]
    if unchanged:
        raise ValueError(f"{', '.join(unchanged)}: already the {preset} preset's value; a variant must change a setting")
    settings = replace(base, **overrides, **({} if device is None else {"device": device}))
    world = cls(name=name, preset=preset, settings=settings, overrides=tuple(sorted(overrides.items())),
                machine_precision=precision)
    # a bad name is one clear error now; whether the device exists is checked where the run executes
    resolve_precision(world.precision_choice, resolve_device(settings.device, available=False))
    return world


def parse_overrides(world: str, pairs, preset: str | None = None) -> dict[str, Any]:
    """``["iterations=12000", "shift_pad=4"]`` -> ``{"iterations": 12000, "shift_pad": 4}`` for ``world``.

    Types follow the preset's values; settings annotated ``int | None`` accept ``none``.
    One clear :class:`ValueError` for an unknown key or a bad value.
    """
    cls = world_class(world)
    base = cls.preset_settings(preset, world)
    tunable = cls.tunable_settings(base)
    optional = {f.name for f in fields(base) if "None" in str(f.type)}  # ``int | None``: "none" allowed
    overrides: dict[str, Any] = {}
    for pair in pairs or ():
        key, sep, text = str(pair).partition("=")
        key, text = key.strip(), text.strip()
        if not sep or key not in tunable:
            raise ValueError(f"a setting of {world} is KEY=VALUE with KEY one of {', '.join(tunable)}; got {pair!r}")
        default = tunable[key]
        try:
            if text.lower() == "none" and key in optional:
                value = None
            elif isinstance(default, str):
                value = text
            elif isinstance(default, bool):
                if text.lower() not in ("true", "false"):
                    raise ValueError
                value = text.lower() == "true"
            elif isinstance(default, int) or default is None:
                value = int(text)
            else:
                value = float(text)
        except ValueError:
            kind = ("true or false" if isinstance(default, bool)
                    else "a whole number" if isinstance(default, int) or default is None else "a number")
            raise ValueError(f"{key} must be {kind}, got {text!r} (in {pair!r})") from None
        overrides[key] = value
    return overrides


def variant_world(name: str, overrides: dict | None = None) -> str:
    """The record world of a variant: ``name`` itself without overrides, else ``name+k1=v1,k2=v2`` (sorted)."""
    if not overrides:
        return name
    return name + "+" + ",".join(f"{key}={overrides[key]}" for key in sorted(overrides))


def method_order(name: str) -> tuple[int, str]:
    """Sort key for tables: the registry's order (BCSO, BCOH, OURS, the baselines, the ablations), unknown last."""
    names = list(KNOWN_METHODS)
    return (names.index(name) if name in names else len(names), name)


__all__ = ["World", "ToyWorld", "MujocoWorld", "REFERENCE_POLICIES", "make_world", "parse_overrides", "variant_world", "world_class",
           "UnknownWorldError", "WORLD_NAMES", "TOY", "rates_by_traffic", "stalled_share", "red_light_compliance",
           "collisions_after_braking",
           "CONDITIONS", "HELDOUT_CONDITIONS", "method_order",
           "MujocoSettings", "ToySettings"]
