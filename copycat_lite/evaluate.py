"""Closed-loop evaluation: run a policy in the real environment and count how its episodes end.

Generic over worlds: an episode's outcome is ``info["outcome"]`` where the world names
one (the toy world's ``success`` / ``collision`` / ``timeout``), else ``terminated`` or
``timeout``; any hidden state a world wants traced (the toy car's speed) is named in
``record_info``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import torch
from tqdm.auto import tqdm

from .data import frames_to_history


@dataclass
class Rollout:
    """One episode: its outcome and per-step traces (hidden state included, for plots).

    Every ``info_traces`` entry has ``steps + 1`` values (the reset included);
    ``actions`` and ``expert_actions`` have ``steps`` rows.
    """

    seed: int
    outcome: str
    steps: int
    total_reward: float
    actions: np.ndarray
    expert_actions: np.ndarray
    info_traces: dict[str, np.ndarray] = field(default_factory=dict)
    frames: np.ndarray | None = None


@dataclass
class Evaluation:
    rollouts: list[Rollout] = field(default_factory=list)
    outcomes: tuple[str, ...] = ()  # the outcomes the world can end an episode with (a rate even when 0)

    def rates(self) -> dict[str, float]:
        """The share of episodes per outcome: the world's outcomes in order, then any others seen."""
        counts = Counter(r.outcome for r in self.rollouts)
        n = max(len(self.rollouts), 1)
        names = list(self.outcomes) + sorted(set(counts) - set(self.outcomes))
        return {name: counts.get(name, 0) / n for name in names}

    def mean_return(self) -> float:
        return float(np.mean([r.total_reward for r in self.rollouts]))


def rollout_policy(
    policy: Callable[[torch.Tensor], np.ndarray] | None,
    make_env: Callable[[], object],
    seeds: Sequence[int],
    history_frames: int,
    keep_frames: bool = False,
    progress: bool = True,
    desc: str = "evaluating",
    takeover_step: int = 0,
    record_info: Sequence[str] = (),
    outcomes: Sequence[str] = (),
) -> Evaluation:
    """Roll out ``policy`` on one env per seed, all in lockstep, batching the policy calls.

    ``policy`` maps ``(B, K, C, H, W)`` float histories in [0, 1] (frame 0 current)
    to ``(B, A)`` actions. At t = 0 the history repeats ``o_0``, exactly as the
    demonstrations do, so evaluation sees what training saw. For the first
    ``takeover_step`` steps the world's own expert drives (its action comes from
    ``info["expert_action"]``), then the policy takes over with the true history;
    ``policy=None`` lets the expert drive throughout. ``record_info`` names
    ``info`` entries to keep per step (e.g. hidden state for plots and metrics);
    ``outcomes`` the world's episode outcomes (:meth:`Evaluation.rates` reports each).
    A method's ``act`` whose method ``reads_previous_action`` is also given ``prev_action``:
    each episode's action executed one step before (the expert's during its steps), zero
    at the reset.
    """
    owner = getattr(policy, "__self__", None)  # the method of a bound ``act``
    reads_previous = bool(getattr(owner, "reads_previous_action", False))
    if policy is None:
        takeover_step = np.iinfo(np.int64).max
    envs = [make_env() for _ in seeds]
    histories, traces, done = [], [], [False] * len(envs)
    for env, seed in zip(envs, seeds):
        obs, info = env.reset(seed=seed)
        histories.append([obs] * history_frames)
        traces.append({"actions": [], "expert": [], "reward": 0.0,
                       "frames": [obs] if keep_frames else None, "outcome": None, "info": info,
                       "recorded": {k: [info.get(k, np.nan)] for k in record_info}})
    bar = tqdm(desc=desc, total=len(envs), disable=not progress, leave=False)
    while not all(done):
        live = [i for i, d in enumerate(done) if not d]
        learner_live = [i for i in live if len(traces[i]["actions"]) >= takeover_step]
        actions = {}
        if learner_live:
            history = frames_to_history(np.stack([np.stack(histories[i]) for i in learner_live]))
            if reads_previous:
                previous = np.stack([traces[i]["actions"][-1] if traces[i]["actions"] else
                                     np.zeros(owner.action_dim, np.float32) for i in learner_live])
                predicted = policy(history, prev_action=torch.from_numpy(previous))
            else:
                predicted = policy(history)
            predicted = np.asarray(predicted, np.float32).reshape(len(learner_live), -1)
            actions = dict(zip(learner_live, predicted))
        for i in live:
            env, trace = envs[i], traces[i]
            # what the expert would do in the state reached (worlds that can say so)
            expert = trace["info"].get("expert_action")
            trace["expert"].append(np.asarray(np.nan if expert is None else expert, np.float32).reshape(-1))
            if i in actions:
                action = actions[i]
            elif expert is None:
                raise ValueError("letting the expert drive needs a world whose info carries 'expert_action'")
            else:
                action = np.asarray(expert, np.float32).reshape(-1)
            obs, reward, terminated, truncated, info = env.step(action)
            trace["info"] = info
            trace["actions"].append(np.array(action, np.float32))
            for key in record_info:
                trace["recorded"][key].append(info.get(key, np.nan))
            trace["reward"] += float(reward)
            if keep_frames:
                trace["frames"].append(obs)
            histories[i] = [obs] + histories[i][:-1]
            if terminated or truncated:
                done[i] = True
                trace["outcome"] = info.get("outcome") or ("terminated" if terminated else "timeout")
                bar.update()
    bar.close()
    evaluation = Evaluation(outcomes=tuple(outcomes))
    for seed, trace in zip(seeds, traces):
        evaluation.rollouts.append(
            Rollout(
                seed=seed,
                outcome=trace["outcome"],
                steps=len(trace["actions"]),
                total_reward=trace["reward"],
                actions=np.asarray(trace["actions"], np.float32),
                expert_actions=np.asarray(trace["expert"], np.float32),
                info_traces={k: np.asarray(v, np.float32) for k, v in trace["recorded"].items()},
                frames=np.stack(trace["frames"]) if keep_frames else None,
            )
        )
    return evaluation
