"""DAgger (Ross et al. 2011): the oracle that asks the expert about the learner's own mistakes.

Every other method here learns from a fixed set of demonstrations. DAgger also
drives: it rolls its current policy out in the real environment, asks the expert
what it would have done in each state the *learner* visited, adds those labelled
states to everything seen so far, and trains again. The copycat shortcut weakens
on such data: the history frames now show the learner's own previous actions,
while the labels are the expert's, so "repeat what the history shows" stops being
right for free. The paper treats it as an oracle (it needs online interaction and
a queryable expert) with a budget of expert queries: 150k on CARLA, 1k on MuJoCo.

:func:`train_dagger` does the whole loop; :class:`DAgger` is its network, a BCOH
(training a ``DAgger`` with :func:`~copycat_lite.train.train` alone gives a BCOH).

1. round 0: ``fit(method, demos)``, plain BCOH on the demonstrations;
2. rounds 1..R: roll the current policy out (fresh env seeds ``env_seed, env_seed+1,
   ...``), label every state it acts in with ``expert_action(env, info)``, aggregate
   with the demonstrations and all earlier rounds, ``fit`` again.

Choices the paper leaves open, and ours:

* **The budget** (``query_budget``, default 1000, the paper's MuJoCo number, not
  rescaled for the toy world) is split evenly over ``rounds`` (default 4); a round
  runs episodes until its share is spent, so the last episode of a round may stop
  early. Every call of ``expert_action`` counts, and a call past the budget raises.
* **Pure learner rollouts** (Ross et al.'s ``beta_i = 0`` after the first round; round
  0, BC on the demonstrations, plays the part of ``beta_1 = 1``).
* **The take-over step** is honoured as in :func:`~copycat_lite.evaluate.rollout_policy`:
  for the first ``takeover_step`` steps the world's own driver (``info["expert_action"]``)
  drives, as it does for every method in evaluation. Those steps are the world's
  set-up, not queries: they are not counted, and their rows enter the data only so
  that later histories can reach back into them (a trainer serving rows from
  ``first_timestep=takeover_step`` never trains on them).
* **Histories of visited states** are built like the demonstrations': the
  aggregated set is a :class:`~copycat_lite.data.Demonstrations`, so
  ``history_indices`` gives ``o_{-k} = o_0`` at an episode start; the policy
  acted on exactly those histories during the rollout.
* **What a_{t-1} means on visited states.** The action that moved the car from
  ``o_{t-1}`` to ``o_t``, and so the one the history frames reveal, is the
  *learner's*; the label ``a_t`` is the *expert's*. The container's rule is that
  ``prev_actions`` is the previous row's ``actions`` (here: the expert's label of the
  previous state, an action nobody executed), so the executed action is kept
  beside it as ``state["executed_action"]`` (for demonstration rows it equals the
  action). BCOH's loss reads neither; an analysis of ``a_{t-1}`` in the history
  (a probe, a residual target) should read ``executed_action``.
* **Retraining** continues from the current weights (a fresh optimiser each round)
  rather than from a new initialisation: the same iteration budget goes further.
  ``fit`` decides the rest; the toy experiment's ``fit`` validates every round on the
  expert's validation demonstrations and serves rows from the take-over step.
* The aggregated set keeps the demonstrations' hidden-state keys that the world's
  ``info`` also carries. Frames are copied into memory when sets are joined.
* ``method.prepare(data, rows)`` is called before every round's ``fit`` with the set that
  round trains on and its rows from the take-over step (those a trainer serving rows from
  ``first_timestep=takeover_step`` serves): a no-op for DAgger unless the velocity
  regularisation is on (BCOH's option), whose targets are then the aggregated set's,
  standardised anew each round over its rows.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from tqdm.auto import tqdm

from ..data import Demonstrations, concatenate_demonstrations, frames_to_history, with_previous_actions
from .bc import BCOH


class DAgger(BCOH):
    """A BCOH network plus DAgger's budget; :func:`train_dagger` trains it."""

    name = "DAgger"
    oracle = True

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 rounds: int = 4, query_budget: int = 1000, backbone: str = "cnn", head_hidden: int = 0,
                 **options):
        super().__init__(history_frames, action_dim, image_size, feature_dim, backbone=backbone,
                         head_hidden=head_hidden, **options)
        if rounds < 1 or query_budget < rounds:
            raise ValueError(f"need rounds >= 1 and query_budget >= rounds, got {rounds} and {query_budget}")
        self.rounds, self.query_budget = rounds, query_budget


def expert_from_info(env, info: dict) -> np.ndarray:
    """The expert's action in the current state, for worlds whose ``info`` carries it (the toy world)."""
    if info.get("expert_action") is None:
        raise ValueError("this world's info has no 'expert_action': pass expert_action=(env, info) -> action")
    return np.asarray(info["expert_action"], np.float32).reshape(-1)


class QueryBudget:
    """Wraps ``expert_action(env, info)``: counts every call and refuses the one past ``budget``."""

    def __init__(self, expert_action: Callable[[Any, dict], np.ndarray], budget: int):
        self.expert_action, self.budget, self.used = expert_action, int(budget), 0

    @property
    def left(self) -> int:
        return self.budget - self.used

    def __call__(self, env, info: dict) -> np.ndarray:
        if self.used >= self.budget:
            raise RuntimeError(f"the expert query budget of {self.budget} is spent")
        self.used += 1
        return np.asarray(self.expert_action(env, info), np.float32).reshape(-1)


@dataclass
class DAggerResult:
    method: DAgger
    expert_queries: int
    data: Demonstrations  # the aggregated set the final policy was trained on
    train_results: list = field(default_factory=list)  # what fit returned: round 0, then each round
    rounds: list[dict] = field(default_factory=list)  # per round: queries, episodes, rows, outcomes


def learner_episode(method, env, seed: int, expert: QueryBudget, queries: int, takeover_step: int,
                    state_keys: Sequence[str]) -> tuple[dict, str]:
    """One episode driven by ``method`` after ``takeover_step``; every state it acts in is labelled.

    Stops when the episode ends or after ``queries`` labels. Returns the episode's
    rows (frames, labels, executed actions, hidden state) and how it ended.
    """
    obs, info = env.reset(seed=seed)
    history = [obs] * method.history_frames  # o_{-k} = o_0, as in the demonstrations
    rows = {"frames": [], "actions": [], "executed": [], "state": {k: [] for k in state_keys}}
    asked, t = 0, 0
    while True:
        if t >= takeover_step:
            if asked == queries:
                return rows, "budget"
            label = expert(env, info)  # what the expert would do in the state the learner reached
            action = method.act(frames_to_history(history))[0]
            asked += 1
        else:  # the world's own driver brings the car up to speed, as in evaluation
            label = action = expert_from_info(env, info)
        rows["frames"].append(obs)
        rows["actions"].append(label)
        rows["executed"].append(np.asarray(action, np.float32).reshape(-1))
        for key in state_keys:
            rows["state"][key].append(info[key])
        obs, _, terminated, truncated, info = env.step(action)
        history = [obs] + history[:-1]
        t += 1
        if terminated or truncated:
            if asked == 0:
                raise ValueError(f"an episode ended at step {t}, before the take-over step {takeover_step}")
            return rows, info.get("outcome") or ("terminated" if terminated else "timeout")


def episode_demonstrations(rows: dict) -> Demonstrations:
    actions = np.stack(rows["actions"]).astype(np.float32)
    n = len(actions)
    prev = with_previous_actions(actions, np.arange(n) == 0)
    state = {k: np.asarray(v) for k, v in rows["state"].items()}
    state["executed_action"] = np.stack(rows["executed"]).astype(np.float32)
    return Demonstrations(
        frames=np.stack(rows["frames"]).astype(np.uint8), actions=actions, prev_actions=prev,
        episode_starts=np.arange(n) == 0, timesteps=np.arange(n, dtype=np.int32),
        episode_index=np.zeros(n, np.int32), state=state,
    )


def train_dagger(
    method: DAgger,
    demos: Demonstrations,
    fit: Callable[[DAgger, Demonstrations], Any],
    make_env: Callable[[], Any],
    *,
    expert_action: Callable[[Any, dict], np.ndarray] = expert_from_info,
    takeover_step: int = 0,
    env_seed: int = 0,
    rounds: int | None = None,
    query_budget: int | None = None,
    progress: bool = True,
) -> DAggerResult:
    """Train ``method`` with DAgger; ``fit(method, data)`` trains it on a demonstration set in place.

    ``expert_action(env, info)`` labels a state (default: the world's
    ``info["expert_action"]``; for MuJoCo-Image e.g. ``lambda env, info:
    expert.act(info["state"])``). ``rounds`` and ``query_budget`` default to the
    method's. Returns the trained method, the number of expert queries, the
    aggregated data and each round's record.
    """
    rounds = method.rounds if rounds is None else rounds
    query_budget = method.query_budget if query_budget is None else query_budget
    if rounds < 1 or query_budget < rounds:
        raise ValueError(f"need rounds >= 1 and query_budget >= rounds, got {rounds} and {query_budget}")
    expert = QueryBudget(expert_action, query_budget)
    shares = [query_budget // rounds + (r < query_budget % rounds) for r in range(rounds)]
    env = make_env()
    _, first_info = env.reset(seed=env_seed)
    state_keys = [k for k in demos.state if k in first_info and k != "executed_action"]
    base = demos if "executed_action" in demos.state else Demonstrations(
        frames=demos.frames, actions=demos.actions, prev_actions=demos.prev_actions,
        episode_starts=demos.episode_starts, timesteps=demos.timesteps, episode_index=demos.episode_index,
        state={**demos.state, "executed_action": demos.actions}, meta=demos.meta)
    parts = [base]

    def prepared(data: Demonstrations) -> Demonstrations:  # the rows fit trains on (see the module's docstring)
        method.prepare(data, np.flatnonzero(data.timesteps >= takeover_step))
        return data

    result = DAggerResult(method, 0, demos, train_results=[fit(method, prepared(demos))])
    next_seed = env_seed
    for round_index in tqdm(range(1, rounds + 1), desc="DAgger rounds", disable=not progress, leave=False):
        share, outcomes, rows_added, episodes = shares[round_index - 1], Counter(), 0, 0
        target = expert.used + share
        while expert.used < target:
            rows, outcome = learner_episode(method, env, next_seed, expert, target - expert.used, takeover_step,
                                            state_keys)
            parts.append(episode_demonstrations(rows))
            outcomes[outcome] += 1
            rows_added += len(rows["actions"])
            episodes, next_seed = episodes + 1, next_seed + 1
        result.data = concatenate_demonstrations(
            parts, meta={**demos.meta, "dagger": {"round": round_index, "expert_queries": expert.used}})
        result.train_results.append(fit(method, prepared(result.data)))
        result.rounds.append({"round": round_index, "queries": share, "episodes": episodes, "rows": rows_added,
                              "outcomes": dict(outcomes), "data_rows": len(result.data)})
    result.expert_queries = expert.used
    return result
