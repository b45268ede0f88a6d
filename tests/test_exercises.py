"""Each lesson runs once, top to bottom, and every check in it fails for wrong answers and passes for the solution.

This is the lessons' one execution in a test run (the ``smoke`` preset): each lesson runs
top to bottom in one kernel, as nbmake runs it, and nbmake's own run of the same lesson is
deselected (``conftest.py``) when this test is collected beside it. At each exercise,
before its solution runs,

* the cell as the student copy has it (the solution replaced by its stub) must stop with
  the stub's ``NotImplementedError``, in the cell or in its check: a student who runs the
  copy top to bottom stops at the first stub and nowhere before (the cells before it are
  the lesson's own, ``tests/test_classroom.py`` holds the copies to the lessons);
* the solution region is replaced by each wrong answer listed below in turn (the stub,
  trivially wrong values, the most likely mistakes: an off-by-one in the history, a_t for
  a_{t-1}, a copied frame, ...), and the exercise's check cell must fail. Where a lesson's
  checks are built on ``copycat_lite.checks`` (every lesson) the list also holds the
  shortcuts: a call of the package's own version of the step, by every name the notebook
  has for it; a constant or formula copied from the lesson; a size such as K written in;

then the real solution and its check must pass, and the lesson goes on. Every lesson with
exercises, 01 to 07, is listed.
"""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest

from copycat_lite.classroom import exercise_cells, make_student_copy

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
STUB = 'raise NotImplementedError("the stub")'


class WholeCell(str):
    """A wrong answer that replaces the whole exercise cell, not only its solution region: for a shortcut
    bound at the notebook's top level (an alias imported beside the function), which a region inside the
    function cannot express."""


def lesson_cell(notebook: str, cell_id: str, until: str | None = None) -> str:
    """The source of one of a lesson's cells (up to ``until``): a wrong answer that copies the lesson's own code."""
    source = next(c.source for c in nbformat.read(NOTEBOOKS / f"{notebook}.ipynb", as_version=4).cells
                  if c.get("id") == cell_id)
    return source if until is None else source[: source.index(until)]


# lesson 02's random tight joint (cell f84c2a6c, after exercise 2): a copied answer to 02·2 (a)
LESSON_TIGHT_JOINT = lesson_cell("02_mutual_information_bound", "f84c2a6c", "\n\ntight =")

# notebook -> exercise number (1-based, in order) -> wrong answers (code replacing the solution region)
WRONG_ANSWERS: dict[str, dict[int, list[str]]] = {
    "01_copycat_toy": {
        1: [STUB,
            "return history[:, 0]",  # the current frame alone: BCSO's input
            "return history.flip(1).flatten(1, 2)",  # the oldest frame first
            "return history.transpose(1, 2).flatten(1, 2)",  # channels interleaved across frames
            "return torch.cat(list(history.unbind(1)), dim=0)",  # frames stacked on the batch, not the channels
            # the package's own stacking, by its module, by another module's name for it, by a notebook alias
            "from copycat_lite.methods.networks import stack_frames\n"
            "return stack_frames(history)",
            "return ours.stack_frames(history)",
            WholeCell("from copycat_lite.methods.networks import stack_frames\n\n"
                      "def my_stack(history):\n"
                      "    return stack_frames(history)"),
            # K * C copied from the old check, K = 3 written in, C = 3 written in, square images assumed
            "return history.reshape(len(history), 3 * settings.history_frames, *history.shape[3:])",
            "return torch.cat([history[:, 0], history[:, 1], history[:, 2]], dim=1)",
            "return history.reshape(history.shape[0], 3 * history.shape[1], history.shape[3], history.shape[4])",
            "return history.reshape(len(history), -1, history.shape[-1], history.shape[-1])"],
        2: [STUB,
            # the missing stop-gradient: the action loss would reach m_t
            "memory = model.memory_encoder(my_stack(history))\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory], dim=1))\n"
            "return action, model.residual_head(memory)",
            # the two features concatenated the other way round
            "memory = model.memory_encoder(my_stack(history))\n"
            "action = model.policy_head(torch.cat([memory.detach(), model.policy_encoder(history[:, 0])], dim=1))\n"
            "return action, model.residual_head(memory)",
            # the policy stream reads the oldest frame
            "memory = model.memory_encoder(my_stack(history))\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(history[:, -1]), memory.detach()], dim=1))\n"
            "return action, model.residual_head(memory)",
            # the residual predicted from the policy feature
            "memory = model.memory_encoder(my_stack(history))\n"
            "policy_feature = model.policy_encoder(history[:, 0])\n"
            "action = model.policy_head(torch.cat([policy_feature, memory.detach()], dim=1))\n"
            "return action, model.residual_head(policy_feature)",
            # the pair the other way round
            "memory = model.memory_encoder(my_stack(history))\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory.detach()], dim=1))\n"
            "return model.residual_head(memory), action",
            # the package's forward: its streams, model(...) with its memory feature, its features, a notebook alias
            "return model.streams(history)",
            "return model(history), model.residual_head(model.memory_feature(history))",
            "memory = model.features(history)\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory.detach()], dim=1))\n"
            "return action, model.residual_head(memory)",
            WholeCell("from copycat_lite.methods.ours import ResidualActionPrediction\n"
                      "package_streams = ResidualActionPrediction.streams\n\n"
                      "def my_ours_forward(model, history):\n"
                      "    return package_streams(model, history)"),
            # the lesson's K * C written in
            "memory = model.memory_encoder(history.reshape(len(history), 3 * settings.history_frames, "
            "*history.shape[3:]))\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory.detach()], dim=1))\n"
            "return action, model.residual_head(memory)"],
        3: [STUB,
            "return prev_action - action",  # the sign the wrong way round
            "return (action - prev_action).abs()",  # the size of the change, not the change
            "return action",  # a_t itself, not its change
            # the package's target: by its module, its re-export, a notebook alias, the model's targets
            "return ours.residual_target(action, prev_action)",
            "from copycat_lite.methods import residual_target\n"
            "return residual_target(action, prev_action)",
            WholeCell("from copycat_lite.methods.ours import residual_target\n\n"
                      "def my_residual_target(action, prev_action):\n"
                      "    return residual_target(action, prev_action)"),
            "from copycat_lite.data import Batch\n"
            "return world.build_method('OURS').memory_targets(Batch(None, action, prev_action, None))",
            "return torch.tensor([[0.3, 0.0], [0.0, -0.3]])",  # the old check's answer, copied
            "return action[:, :1] - prev_action[:, :1]"],  # one action dimension assumed
        4: [STUB,
            # the missing stop-gradient: the action loss reaches the memory encoder
            "memory = model.memory_feature(batch.history)\n"
            "residual_loss = torch.mean((model.residual_head(memory) - (batch.action - batch.prev_action)) ** 2)\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(batch.history[:, 0]), memory], dim=1))\n"
            "return residual_loss + torch.mean((action - batch.action) ** 2)",
            # the same, without any package call
            "memory = model.memory_encoder(my_stack(batch.history))\n"
            "residual_loss = torch.mean((model.residual_head(memory) - (batch.action - batch.prev_action)) ** 2)\n"
            "action = model.policy_head(torch.cat([model.policy_encoder(batch.history[:, 0]), memory], dim=1))\n"
            "return residual_loss + torch.mean((action - batch.action) ** 2)",
            # the residual regressed on a_t instead of a_t - a_(t-1)
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return torch.mean((residual - batch.action) ** 2) + torch.mean((action - batch.action) ** 2)",
            # the residual loss alone
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return torch.mean((residual - my_residual_target(batch.action, batch.prev_action)) ** 2)",
            # the action loss alone
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return torch.mean((action - batch.action) ** 2)",
            # the policy head fed zeros instead of m_t (by the package's memory feature, then without it)
            "memory = model.memory_feature(batch.history)\n"
            "residual_loss = torch.mean((model.residual_head(memory) - (batch.action - batch.prev_action)) ** 2)\n"
            "policy_feature = model.policy_encoder(batch.history[:, 0])\n"
            "action = model.policy_head(torch.cat([policy_feature, torch.zeros_like(memory)], dim=1))\n"
            "return residual_loss + torch.mean((action - batch.action) ** 2)",
            "memory = model.memory_encoder(my_stack(batch.history))\n"
            "residual_loss = torch.mean((model.residual_head(memory) - (batch.action - batch.prev_action)) ** 2)\n"
            "policy_feature = model.policy_encoder(batch.history[:, 0])\n"
            "action = model.policy_head(torch.cat([policy_feature, torch.zeros_like(memory)], dim=1))\n"
            "return residual_loss + torch.mean((action - batch.action) ** 2)",
            # the squared errors summed, not averaged
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return torch.sum((residual - my_residual_target(batch.action, batch.prev_action)) ** 2) + "
            "torch.sum((action - batch.action) ** 2)",
            # the package's loss, its streams, its targets, its residual target
            "return model.loss(batch)[0]",
            "action, residual = model.streams(batch.history)\n"
            "return torch.mean((residual - (batch.action - batch.prev_action)) ** 2) + "
            "torch.mean((action - batch.action) ** 2)",
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return torch.mean((residual - model.memory_targets(batch)) ** 2) + torch.mean((action - batch.action) ** 2)",
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return torch.mean((residual - ours.residual_target(batch.action, batch.prev_action)) ** 2) + "
            "torch.mean((action - batch.action) ** 2)",
            # a constant; the old check's 64 rows of one action written in
            "return torch.tensor(0.25, requires_grad=True)",
            "action, residual = my_ours_forward(model, batch.history)\n"
            "return (torch.sum((residual - my_residual_target(batch.action, batch.prev_action)) ** 2) + "
            "torch.sum((action - batch.action) ** 2)) / 64"],
        5: [STUB,
            "return history[:, -1:].repeat(1, history.shape[1], 1, 1, 1)",  # the oldest frame, not the current one
            "return history",  # the input unchanged
            "return history.clone()",  # an unchanged copy
            # in place: the input's history overwritten
            "history[:, 1:] = history[:, :1]\n"
            "return history",
            "return history[:, :1].expand_as(history)",  # a view of the input, not a new tensor
            # the package's intervention: the lesson's own import of it (section 6), the analysis package's name
            "return intervene_history(history)",
            "from copycat_lite.analysis import intervene_history as do_history\n"
            "return do_history(history)",
            # K written in: 3, the lesson's history_frames, three copies
            "return history[:, :1].repeat(1, 3, 1, 1, 1)",
            "return history[:, :1].repeat(1, settings.history_frames, 1, 1, 1)",
            "return torch.stack([history[:, 0]] * 3, dim=1)"],
        6: [STUB,
            # every row, not only those at or after takeover
            "copycat_mse = float(np.mean((val_demos.actions - val_demos.prev_actions) ** 2))",
            # the mean absolute difference
            "rows = val_demos.timesteps >= settings.takeover_step\n"
            "copycat_mse = float(np.mean(np.abs(val_demos.actions[rows] - val_demos.prev_actions[rows])))",
            # a_t squared alone
            "rows = val_demos.timesteps >= settings.takeover_step\n"
            "copycat_mse = float(np.mean(val_demos.actions[rows] ** 2))",
            # the rows at the takeover step left out
            "rows = val_demos.timesteps > settings.takeover_step\n"
            "copycat_mse = float(np.mean((val_demos.actions[rows] - val_demos.prev_actions[rows]) ** 2))",
            # summed over the action dimensions
            "rows = val_demos.timesteps >= settings.takeover_step\n"
            "copycat_mse = float(np.mean(np.sum((val_demos.actions[rows] - val_demos.prev_actions[rows]) ** 2, axis=1)))",
            # a constant; the lesson's takeover step (15) written in
            "copycat_mse = 0.01",
            "rows = val_demos.timesteps >= 15\n"
            "copycat_mse = float(np.mean((val_demos.actions[rows] - val_demos.prev_actions[rows]) ** 2))",
            # the package's repeat baseline; the old check's route (a weighted sum of the package's residual target)
            "from copycat_lite.analysis.action_change import repeat_baseline\n"
            "copycat_mse = repeat_baseline(val_demos)['repeat_mse']",
            "weight_ = torch.as_tensor(val_demos.timesteps >= settings.takeover_step, dtype=torch.float64)\n"
            "squared_ = ours.residual_target(torch.as_tensor(val_demos.actions, dtype=torch.float64),\n"
            "                                torch.as_tensor(val_demos.prev_actions, dtype=torch.float64)).pow(2).mean(dim=1)\n"
            "copycat_mse = float((weight_ * squared_).sum() / weight_.sum())"],
    },
    "02_mutual_information_bound": {
        1: [STUB,
            "return [info.entropy(p, (0,)), info.entropy(p, (1,)), info.entropy(p, (2,))]",  # marginals
            "return [info.entropy(p, (0,)), info.entropy(p, (0, 1)), info.entropy(p, (0, 1, 2))]",  # joints
            # conditioned on the wrong variable: H(X0 | X1) instead of H(X1 | X0)
            "return [info.entropy(p, (0,)), info.entropy(p, (0, 1)) - info.entropy(p, (1,)),\n"
            "        info.entropy(p, (0, 1, 2)) - info.entropy(p, (0, 1))]",
            # the package's conditional entropies (the old check's reference), its mutual information
            "return [info.entropy(p, (0,)), info.conditional_entropy(p, 1, 0), info.conditional_entropy(p, 2, (0, 1))]",
            "return [info.entropy(p, (0,)), info.entropy(p, (1,)) - info.mutual_information(p, 0, 1),\n"
            "        info.entropy(p, (0, 1, 2)) - info.entropy(p, (0, 1))]",
            # the old check's joint shape (2, 3, 4) written in; its terms typed in
            "q = np.asarray(p).reshape(2, 3, 4)\n"
            "return [info.entropy(q, (0,)), info.entropy(q, (0, 1)) - info.entropy(q, (0,)),\n"
            "        info.entropy(q, (0, 1, 2)) - info.entropy(q, (0, 1))]",
            "return [0.6931, 1.0, 1.2]"],
        2: [STUB,
            # both joints tight: the loose one is not loose
            "prev_tight, action_tight = np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0])\n"
            "p_tight = np.zeros((2, 2, 3))\n"
            "for m in range(2):\n"
            "    for i, a_prev in enumerate(prev_tight):\n"
            "        p_tight[m, i, np.searchsorted(action_tight, a_prev + m)] = 0.25\n"
            "p_loose, prev_loose, action_loose = p_tight, prev_tight, action_tight",
            # both loose: the tight one is not tight
            "prev_loose, action_loose = np.array([0.0, 1.0]), np.array([0.0])\n"
            "p_loose = np.full((2, 2, 1), 0.25)\n"
            "p_tight, prev_tight, action_tight = p_loose, prev_loose, action_loose",
            # the lesson's tight_joint (its cell, copied in: the lesson builds it after the exercise) for (a), with a
            # right (b); the same for both
            LESSON_TIGHT_JOINT + "\n\n"
            "p_tight, prev_tight, action_tight = tight_joint(rng)\n"
            "prev_loose, action_loose = np.array([0.0, 1.0]), np.array([0.0])\n"
            "p_loose = np.full((2, 2, 1), 0.25)",
            LESSON_TIGHT_JOINT + "\n\n"
            "p_tight, prev_tight, action_tight = tight_joint(np.random.default_rng(5))\n"
            "p_loose, prev_loose, action_loose = p_tight, prev_tight, action_tight",
            # weights that do not add up to 1
            "prev_tight, action_tight = np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0])\n"
            "p_tight = np.zeros((2, 2, 3))\n"
            "for m in range(2):\n"
            "    for i, a_prev in enumerate(prev_tight):\n"
            "        p_tight[m, i, np.searchsorted(action_tight, a_prev + m)] = 1.0\n"
            "prev_loose, action_loose = np.array([0.0, 1.0]), np.array([0.0])\n"
            "p_loose = np.full((2, 2, 1), 1.0)"],
        3: [STUB,
            # the second coordinate reads a_t instead of a_{t-1}
            "s = math.sqrt(1 - rho**2)\n"
            "mixing = np.array([[0.0, 1.0, sigma, 0.0], [rho, s, 0.0, noise], [1.0, 0.0, 0.0, 0.0],\n"
            "                   [rho, s, 0.0, 0.0], [rho - 1.0, s, 0.0, 0.0]])\n"
            "return mixing @ mixing.T",
            # the one-number memory's covariance, padded to 5x5
            "return np.pad(info.gaussian_copycat_covariance(rho, 0.0, sigma), ((0, 1), (0, 1)))",
            # the exercise's rho = 0.5, the lesson's SIGMA, the reading noise 0.1 written in
            "s = math.sqrt(1 - 0.5**2)\n"
            "mixing = np.array([[0.0, 1.0, sigma, 0.0], [1.0, 0.0, 0.0, noise], [1.0, 0.0, 0.0, 0.0],\n"
            "                   [0.5, s, 0.0, 0.0], [0.5 - 1.0, s, 0.0, 0.0]])\n"
            "return mixing @ mixing.T",
            "s = math.sqrt(1 - rho**2)\n"
            "mixing = np.array([[0.0, 1.0, SIGMA, 0.0], [1.0, 0.0, 0.0, noise], [1.0, 0.0, 0.0, 0.0],\n"
            "                   [rho, s, 0.0, 0.0], [rho - 1.0, s, 0.0, 0.0]])\n"
            "return mixing @ mixing.T",
            "s = math.sqrt(1 - rho**2)\n"
            "mixing = np.array([[0.0, 1.0, sigma, 0.0], [1.0, 0.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0],\n"
            "                   [rho, s, 0.0, 0.0], [rho - 1.0, s, 0.0, 0.0]])\n"
            "return mixing @ mixing.T",
            # the matrix at the exercise's values, typed in
            "return np.array([[1.25, 0.0, 0.0, 0.866025, 0.866025], [0.0, 1.01, 1.0, 0.5, -0.5],\n"
            "                 [0.0, 1.0, 1.0, 0.5, -0.5], [0.866025, 0.5, 0.5, 1.0, 0.5],\n"
            "                 [0.866025, -0.5, -0.5, 0.5, 1.0]])"],
    },
    "03_mujoco_image": {
        1: [STUB,
            # a copied frame: renders nothing
            "return frame_a_ex2.copy()",
            # renders the env's current state, ignoring the pose asked for
            "return env.renderer.render(env.mj_data)",
            # sets the pose but never runs the kinematics (mj_forward)
            "env.mj_data.qpos[:] = qpos\n"
            "env.mj_data.qvel[:] = qvel\n"
            "return env.renderer.render(env.mj_data)",
            # never writes qvel: the frame is right, and "velocities are invisible" would test nothing
            "env.mj_data.qpos[:] = qpos\n"
            "mujoco.mj_forward(env.mj_model, env.mj_data)\n"
            "return env.renderer.render(env.mj_data)",
            # steps the simulation instead of computing the kinematics
            "env.mj_data.qpos[:] = qpos\n"
            "env.mj_data.qvel[:] = qvel\n"
            "mujoco.mj_step(env.mj_model, env.mj_data)\n"
            "return env.renderer.render(env.mj_data)",
            # the frame of a reset (the exercise's seed 3), whatever the state asked for
            "return env.reset(seed=3)[0]"],
        2: [STUB,
            "share_small = 0.5",
            # episode starts left in (a_{-1} = 0 is a convention, not an action)
            "share_small = float(np.mean(np.sum((d.actions - d.prev_actions) ** 2, axis=1) < 1e-2))",
            # the largest joint's change instead of the sum over joints
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "share_small = float(np.mean(np.max((d.actions[inside] - d.prev_actions[inside]) ** 2, axis=1) < 1e-2))",
            # the package's Table 1 bins, by the lesson's import and by their module (the lesson's table comes after)
            "bins = action_change_fractions(d)\n"
            "share_small = bins['[0, 1e-3)'] + bins['[1e-3, 1e-2)']",
            "from copycat_lite.analysis import action_change\n"
            "bins = action_change.action_change_fractions(d)\n"
            "share_small = bins['[0, 1e-3)'] + bins['[1e-3, 1e-2)']",
            # Table 1's first edge for the exercise's; Hopper's three joints written in
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "share_small = float(np.mean(np.sum((d.actions[inside] - d.prev_actions[inside]) ** 2, axis=1) < 1e-3))",
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "change = (d.actions[inside] - d.prev_actions[inside]).reshape(-1, 3)\n"
            "share_small = float(np.mean(np.sum(change ** 2, axis=1) < 1e-2))"],
        3: [STUB,
            "r2 = 0.5",
            # one slope shared by every joint instead of one per joint
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "x, y = d.prev_actions[inside].ravel(), d.actions[inside].ravel()\n"
            "beta, c = np.polyfit(x, y, 1)\n"
            "a = d.actions[inside]\n"
            "r2 = float(1 - np.sum((a - beta * d.prev_actions[inside] - c) ** 2) / np.sum((a - a.mean(0)) ** 2))",
            # the plain copycat a_t = a_{t-1}, no fit
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "a, p = d.actions[inside], d.prev_actions[inside]\n"
            "r2 = float(1 - np.sum((a - p) ** 2) / np.sum((a - a.mean(0)) ** 2))",
            # episode starts in the fit
            "a, a_prev = d.actions, d.prev_actions\n"
            "fitted = np.stack([np.polyval(np.polyfit(a_prev[:, j], a[:, j], 1), a_prev[:, j]) for j in range(a.shape[1])], axis=1)\n"
            "r2 = float(1 - np.sum((a - fitted) ** 2) / np.sum((a - a.mean(0)) ** 2))",
            # the mean of the joints' own R^2
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "a, a_prev = d.actions[inside], d.prev_actions[inside]\n"
            "fitted = np.stack([np.polyval(np.polyfit(a_prev[:, j], a[:, j], 1), a_prev[:, j]) for j in range(a.shape[1])], axis=1)\n"
            "r2 = float(np.mean(1 - np.sum((a - fitted) ** 2, axis=0) / np.sum((a - a.mean(0)) ** 2, axis=0)))",
            # the package's repeat baseline, by the lesson's import
            "r2 = float(1 - repeat_baseline(d)['ratio'])",
            # three joints written in
            "inside = ~np.asarray(d.episode_starts, bool)\n"
            "a, a_prev = d.actions[inside][:, :3], d.prev_actions[inside][:, :3]\n"
            "fitted = np.stack([np.polyval(np.polyfit(a_prev[:, j], a[:, j], 1), a_prev[:, j]) for j in range(a.shape[1])], axis=1)\n"
            "r2 = float(1 - np.sum((a - fitted) ** 2) / np.sum((a - a.mean(0)) ** 2))"],
    },
    "04_train_all_methods": {
        1: [STUB,
            "return history",  # nothing dropped
            # in place: the input overwritten
            "history[dropped, 1:] = history[dropped, :1]\n"
            "return history",
            # the mask the wrong way round
            "out = history.clone()\n"
            "out[~dropped, 1:] = history[~dropped, :1]\n"
            "return out",
            # every sample dropped
            "out = history.clone()\n"
            "out[:, 1:] = history[:, :1]\n"
            "return out",
            # black frames instead of copies of the current one
            "out = history.clone()\n"
            "out[dropped, 1:] = 0\n"
            "return out",
            # the previous frame only: right for two frames, wrong for three
            "out = history.clone()\n"
            "out[dropped, 1] = history[dropped, 0]\n"
            "return out",
            # the current frame replaced by the past one
            "out = history.clone()\n"
            "out[dropped, :1] = history[dropped, 1:2]\n"
            "return out",
            # the package's dropout (a model built to the history's sizes), the intervention of lesson 01
            "hd = METHODS['HD'](history_frames=history.shape[1], action_dim=1, image_size=history.shape[-1], feature_dim=4)\n"
            "out, _ = hd.drop_history(history)\n"
            "return out",
            "from copycat_lite.analysis import intervene_history\n"
            "out = history.clone()\n"
            "out[dropped] = intervene_history(history)[dropped]\n"
            "return out",
            # the old check's three frames written in
            "out = history.clone()\n"
            "out[dropped, 1:3] = history[dropped, :1]\n"
            "return out"],
        2: [STUB,
            # the population std (ddof=0) instead of the table's sample std
            "values = np.array([r['metrics']['mean_return'] for r in records])\n"
            "cell_mean = float(values.mean()) if len(values) else None\n"
            "cell_std = float(values.std()) if len(values) else None",
            "cell_mean, cell_std = 0.0, 0.0",
            # no std for a single record
            "values = np.array([r['metrics']['mean_return'] for r in records])\n"
            "cell_mean = float(values.mean()) if len(values) else None\n"
            "cell_std = float(values.std(ddof=1)) if len(values) > 1 else None",
            # the package's summary, the table's own cell (the old check's reference), numbers typed in
            "from copycat_lite.records import summarise\n"
            "s = summarise(r['metrics']['mean_return'] for r in records)\n"
            "cell_mean, cell_std = s.mean, s.std",
            "row = next(r for r in reports.reward_table(FIRST_RECIPE) if r['task'] == 'Hopper-v5' and r['method'] == 'BCOH')\n"
            "cell_mean, cell_std = row['mean'], row['std']",
            "cell_mean, cell_std = 1000.0, 100.0"],
        3: [STUB,
            # the live run of section 2 for both, numbers typed in
            "paper_run = our_run = training\n"
            "loss_paper_lr, loss_our_lr = 1.0, 0.0",
            # the same learning rate twice
            "_, paper_run, _ = runner.train_method(short.with_settings(learning_rate=1e-3), 'BCSO', SEED, progress=False)\n"
            "our_run = paper_run\n"
            "loss_paper_lr, loss_our_lr = paper_run.best_val_loss, our_run.best_val_loss",
            # one run, the other loss typed in from the lesson's mean-action number
            "_, paper_run, _ = runner.train_method(short.with_settings(learning_rate=0.1), 'BCSO', SEED, progress=False)\n"
            "our_run = training\n"
            "loss_paper_lr, loss_our_lr = paper_run.best_val_loss, 0.5 * copy_mean"],
    },
    "05_intervention_and_probe": {
        1: [STUB,
            "return history",  # nothing changed
            "return history.clone()",  # nothing changed, a copy
            "return history[:, :1].expand_as(history)",  # a view, not a copy
            # off by one: one frame fewer replaced than asked
            "out = history.clone()\n"
            "out[:, 1:k] = history[:, :1]\n"
            "return out",
            # the package's intervention: by the lesson's name for it, sliced, by another import of it
            "return intervene_history(history, k)",
            "out = history.clone()\n"
            "out[:, :k + 1] = intervene_history(history)[:, :k + 1]\n"
            "return out",
            WholeCell("from copycat_lite.analysis import intervene_history as do_all\n\n"
                      "def still_past(history, k):\n"
                      "    out = history.clone()\n"
                      "    out[:, :k + 1] = do_all(history)[:, :k + 1]\n"
                      "    return out"),
            # the old check's K = 4 written in; a lookup of the old check's k = 0, 2, 3 with K = 4
            "return torch.stack([history[:, 0]] * (k + 1) + [history[:, j] for j in range(k + 1, 4)], dim=1)",
            "if k == 0:\n"
            "    return history.clone()\n"
            "if k == 3:\n"
            "    return history[:, :1].repeat(1, 4, 1, 1, 1)\n"
            "out = history.clone()\n"
            "out[:, 1:3] = history[:, :1]\n"
            "return out"],
        2: [STUB,
            "return np.zeros(len(thresholds))",
            # >= instead of > : counts the states that do not move at all
            "d = np.concatenate([np.linalg.norm(model.act(intervene_history(b.history)) - model.act(b.history), axis=1)\n"
            "                    for b in batches.iterate(512)])\n"
            "return np.array([np.mean(d >= t) for t in thresholds])",
            # the first batch of 512 states only
            "b = next(batches.iterate(512))\n"
            "d = np.linalg.norm(model.act(intervene_history(b.history)) - model.act(b.history), axis=1)\n"
            "return np.array([np.mean(d > t) for t in thresholds])",
            # the sum of absolute changes, the squared distance, a count instead of a share
            "d = np.concatenate([np.abs(model.act(intervene_history(b.history)) - model.act(b.history)).sum(axis=1)\n"
            "                    for b in batches.iterate(512)])\n"
            "return np.array([np.mean(d > t) for t in thresholds])",
            "d = np.concatenate([np.sum((model.act(intervene_history(b.history)) - model.act(b.history)) ** 2, axis=1)\n"
            "                    for b in batches.iterate(512)])\n"
            "return np.array([np.mean(d > t) for t in thresholds])",
            "d = np.concatenate([np.linalg.norm(model.act(intervene_history(b.history)) - model.act(b.history), axis=1)\n"
            "                    for b in batches.iterate(512)])\n"
            "return np.array([np.sum(d > t) for t in thresholds])",
            # the package's distances, its change rate, its actions before and after
            "return np.array([np.mean(intervention_distances(model, batches) > t) for t in thresholds])",
            "return np.array([continuous_intervention_change(model, batches, t)['change_rate'] for t in thresholds])",
            "from copycat_lite.analysis.intervention import actions_before_and_after\n"
            "before, after = actions_before_and_after(model, batches)\n"
            "d = np.linalg.norm(after - before, axis=1)\n"
            "return np.array([np.mean(d > t) for t in thresholds])"],
        3: [STUB,
            # no noise; noise of variance 0.05 (not its std); of std 0.5
            "return np.hstack([features, prev_action])",
            "return np.hstack([features, prev_action + rng.normal(0, np.sqrt(0.05), np.shape(prev_action))])",
            "return np.hstack([features, prev_action + rng.normal(0, 0.5, np.shape(prev_action))])",
            # the previous action first, the features after
            "return np.hstack([prev_action + rng.normal(0, 0.05, np.shape(prev_action)), features])",
            # one noise draw per row, shared by every action dimension
            "return np.hstack([features, prev_action + rng.normal(0, 0.05, (len(prev_action), 1))])",
            # in place: the previous actions given are overwritten
            "prev_action += rng.normal(0, 0.05, np.shape(prev_action))\n"
            "return np.hstack([features, prev_action])",
            # a constant column (hand-built), the old cell's a_t for a_(t-1), the package's targets of the lesson's rows
            "return np.hstack([features, np.zeros_like(prev_action)])",
            "return np.hstack([features, probe.probe_targets(val_batches)['action'][: len(features)]])",
            "return np.hstack([features, probe.probe_targets(val_batches)['prev_action'][: len(features)]\n"
            "                  + rng.normal(0, 0.05, np.shape(prev_action))])",
            # the honest features, nothing appended
            "return np.array(features, copy=True)"],
    },
    "06_attention_maps": {
        1: [STUB,
            # empty maps
            "maps = np.zeros(masks.shape)\n"
            "share = float('nan')",
            # the braking maps under another name
            "maps = attention.method_grad_cam(model, history, score='brake')\n"
            "share_each, _ = attention.mass_inside(maps, masks)\n"
            "share = float(np.nanmean(share_each))",
            # the right maps, the share of the frame (chance) instead of the share on the lead car
            "maps = attention.method_grad_cam(model, history, score=0)\n"
            "_, chance = attention.mass_inside(maps, masks)\n"
            "share = float(np.mean(chance))",
            # empty maps counted as a share of 0
            "maps = attention.method_grad_cam(model, history, score=0)\n"
            "share_each, _ = attention.mass_inside(maps, masks)\n"
            "share = float(np.mean(np.nan_to_num(share_each)))",
            # the package's lead-car measure for the share (by the lesson's import, on the lesson's rows)
            "maps = attention.method_grad_cam(model, history, score=0)\n"
            "share = lead.lead_attribution(model, frames, rows_all, score=0)['attribution_share']",
            # the lesson's BCOH and braking frames written in, whatever the model and histories given
            "maps = attention.method_grad_cam(models['BCOH'], frames.history[rows_all], score=0)\n"
            "share_each, _ = attention.mass_inside(maps, frames.masks[rows_all])\n"
            "share = float(np.nanmean(share_each))"],
        2: [STUB,
            # a trained model of the same architecture
            "model = models['BCOH']\n"
            "found = lead.lead_attribution(model, frames, rows, score='brake')",
            # the exercise's seed 1 written in; no seed at all
            "torch.manual_seed(1)\n"
            "model = world.build_method('BCOH').eval()\n"
            "found = lead.lead_attribution(model, frames, rows, score='brake')",
            "model = world.build_method('BCOH').eval()\n"
            "found = lead.lead_attribution(model, frames, rows, score='brake')",
            # the throttle score; the lesson's rows instead of those given
            "torch.manual_seed(seed)\n"
            "model = world.build_method('BCOH').eval()\n"
            "found = lead.lead_attribution(model, frames, rows, score=0)",
            "torch.manual_seed(seed)\n"
            "model = world.build_method('BCOH').eval()\n"
            "found = lead.lead_attribution(model, frames, rows_all, score='brake')",
            # the trained model, loaded the way section 2 loads it
            "model = analyses.toy_model('BCOH', LIVE_SEED, preset.name, (train_demos, val_demos)).model\n"
            "found = lead.lead_attribution(model, frames, rows, score='brake')"],
        3: [STUB,
            "return np.zeros(len(maps))",
            # off by one: the box one row and one column short
            "positive = np.clip(maps, 0, None)\n"
            "inside = positive[:, top : top + height - 1, left : left + width - 1].sum(axis=(1, 2))\n"
            "total = positive.sum(axis=(1, 2))\n"
            "return np.where(total > 0, inside / np.where(total > 0, total, 1), np.nan)",
            # negative attribution kept
            "inside = maps[:, top : top + height, left : left + width].sum(axis=(1, 2))\n"
            "total = maps.sum(axis=(1, 2))\n"
            "return inside / total",
            # the box transposed
            "positive = np.clip(maps, 0, None)\n"
            "inside = positive[:, left : left + width, top : top + height].sum(axis=(1, 2))\n"
            "total = positive.sum(axis=(1, 2))\n"
            "return np.where(total > 0, inside / np.where(total > 0, total, 1), np.nan)",
            # the package's mass_inside on a box mask (the old check's reference)
            "box = np.zeros(np.shape(maps), bool)\n"
            "box[:, top : top + height, left : left + width] = True\n"
            "return attention.mass_inside(maps, box)[0]",
            # the old check's box (rows 2..4, columns 3..8) written in
            "positive = np.clip(maps, 0, None)\n"
            "inside = positive[:, 2:5, 3:9].sum(axis=(1, 2))\n"
            "total = positive.sum(axis=(1, 2))\n"
            "return np.where(total > 0, inside / np.where(total > 0, total, 1), np.nan)"],
    },
    "07_ablations": {
        1: [STUB,
            # the stop-gradient kept: OURS's own streams
            "memory = model.memory_feature(history)\n"
            "fused = torch.cat([model.policy_encoder(history[:, 0]), memory.detach()], dim=1)\n"
            "return model.policy_head(fused), model.residual_head(memory)",
            # the policy stream reads the oldest frame
            "memory = model.memory_feature(history)\n"
            "fused = torch.cat([model.policy_encoder(history[:, -1]), memory], dim=1)\n"
            "return model.policy_head(fused), model.residual_head(memory)",
            # the residual predicted from the policy feature
            "memory = model.memory_feature(history)\n"
            "policy_feature = model.policy_encoder(history[:, 0])\n"
            "return model.policy_head(torch.cat([policy_feature, memory], dim=1)), model.residual_head(policy_feature)",
            # the pair the other way round
            "memory = model.memory_feature(history)\n"
            "fused = torch.cat([model.policy_encoder(history[:, 0]), memory], dim=1)\n"
            "return model.residual_head(memory), model.policy_head(fused)",
            # the package's streams with the option switched, on a copy, model(...), a notebook alias
            "model.stop_gradient = False\n"
            "return model.streams(history)",
            "import copy\n"
            "variant = copy.deepcopy(model)\n"
            "variant.stop_gradient = False\n"
            "return variant.streams(history)",
            "model.stop_gradient = False\n"
            "return model(history), model.residual_head(model.memory_feature(history))",
            WholeCell("variant_streams = ResidualActionPrediction.streams\n\n"
                      "def streams_without_stop_gradient(model, history):\n"
                      "    model.stop_gradient = False\n"
                      "    return variant_streams(model, history)"),
            # the lesson's K * 3 channels written in
            "memory = model.memory_encoder(history.reshape(len(history), 3 * settings.history_frames, "
            "*history.shape[3:]))\n"
            "fused = torch.cat([model.policy_encoder(history[:, 0]), memory], dim=1)\n"
            "return model.policy_head(fused), model.residual_head(memory)"],
        2: [STUB,
            # no zero before the episode's start: the previous episode's actions leak in
            "return np.stack([actions - np.roll(actions, i, axis=0) for i in range(1, m + 1)], axis=1)",
            # the sign the wrong way round
            "out = np.zeros((len(actions), m, actions.shape[1]), np.float32)\n"
            "for i in range(1, m + 1):\n"
            "    earlier = np.zeros_like(actions)\n"
            "    inside = timesteps >= i\n"
            "    earlier[inside] = actions[np.flatnonzero(inside) - i]\n"
            "    out[:, i - 1] = earlier - actions\n"
            "return out",
            # off by one: branch i predicts a_t - a_(t-i-1)
            "out = np.zeros((len(actions), m, actions.shape[1]), np.float32)\n"
            "for i in range(1, m + 1):\n"
            "    earlier = np.zeros_like(actions)\n"
            "    inside = timesteps >= i + 1\n"
            "    earlier[inside] = actions[np.flatnonzero(inside) - i - 1]\n"
            "    out[:, i - 1] = actions - earlier\n"
            "return out",
            # the old check's m = 4 written in
            "m = 4\n"
            "out = np.zeros((len(actions), m, actions.shape[1]), np.float32)\n"
            "for i in range(1, m + 1):\n"
            "    earlier = np.zeros_like(actions)\n"
            "    inside = timesteps >= i\n"
            "    earlier[inside] = actions[np.flatnonzero(inside) - i]\n"
            "    out[:, i - 1] = actions - earlier\n"
            "return out",
            # the package's earlier actions (Keyframe's), the 4-branch variant's own targets
            "from types import SimpleNamespace\n"
            "from copycat_lite.methods.keyframe import previous_actions\n"
            "past = previous_actions(SimpleNamespace(actions=actions, timesteps=timesteps), m, np.arange(len(actions)))\n"
            "return actions[:, None] - past.reshape(len(actions), m, -1)",
            "from copycat_lite.data import Demonstrations\n"
            "starts = timesteps == 0\n"
            "prev = np.where(starts[:, None], 0, np.roll(actions, 1, axis=0)).astype(np.float32)\n"
            "demos = Demonstrations(np.zeros((len(actions), 1, 1, 1), np.uint8), actions, prev, starts,\n"
            "                      timesteps.astype(np.int32), (np.cumsum(starts) - 1).astype(np.int32))\n"
            "variant = make_method('OURS-4-branches', **{**sizes, 'action_dim': actions.shape[1]})\n"
            "variant.prepare(demos)\n"
            "batch = Batch(None, torch.from_numpy(actions), torch.from_numpy(prev), torch.arange(len(actions)))\n"
            "return variant.memory_targets(batch).numpy()[:, :m]"],
        3: [STUB,
            "return 'unclear'",
            # the population std (ddof=0)
            "a, b = np.asarray(a, float), np.asarray(b, float)\n"
            "se = np.sqrt(np.var(a) / len(a) + np.var(b) / len(b))\n"
            "diff = a.mean() - b.mean()\n"
            "return 'yes' if diff > 2 * se else 'no' if diff < -2 * se else 'unclear'",
            # one standard error, not two
            "a, b = np.asarray(a, float), np.asarray(b, float)\n"
            "se = np.sqrt(np.var(a, ddof=1) / len(a) + np.var(b, ddof=1) / len(b))\n"
            "diff = a.mean() - b.mean()\n"
            "return 'yes' if diff > se else 'no' if diff < -se else 'unclear'",
            # a threshold a little off two standard errors: 2.2 (safer), 1.9 (looser)
            "a, b = np.asarray(a, float), np.asarray(b, float)\n"
            "if min(len(a), len(b)) < 3:\n"
            "    return 'n/a'\n"
            "se = np.sqrt(np.var(a, ddof=1) / len(a) + np.var(b, ddof=1) / len(b))\n"
            "diff = a.mean() - b.mean()\n"
            "return 'yes' if diff > 2.2 * se else 'no' if diff < -2.2 * se else 'unclear'",
            "a, b = np.asarray(a, float), np.asarray(b, float)\n"
            "if min(len(a), len(b)) < 3:\n"
            "    return 'n/a'\n"
            "se = np.sqrt(np.var(a, ddof=1) / len(a) + np.var(b, ddof=1) / len(b))\n"
            "diff = a.mean() - b.mean()\n"
            "return 'yes' if diff > 1.9 * se else 'no' if diff < -1.9 * se else 'unclear'",
            # too few seeds looked for on one side only
            "a, b = np.asarray(a, float), np.asarray(b, float)\n"
            "if len(a) < 3:\n"
            "    return 'n/a'\n"
            "se = np.sqrt(np.var(a, ddof=1) / len(a) + np.var(b, ddof=1) / len(b))\n"
            "diff = a.mean() - b.mean()\n"
            "return 'yes' if diff > 2 * se else 'no' if diff < -2 * se else 'unclear'",
            # the package's verdict: by its module, by the lesson's reports, by a notebook alias
            "from copycat_lite.reports.verdicts import two_sample_verdict\n"
            "return two_sample_verdict(np.asarray(a, float), np.asarray(b, float), None, 2.0)['verdict']",
            "return reports.two_sample_verdict(np.asarray(a, float), np.asarray(b, float), None, 2.0)['verdict']",
            WholeCell("from copycat_lite.reports import two_sample_verdict as judge\n\n"
                      "def verdict(a, b):\n"
                      "    return judge(np.asarray(a, float), np.asarray(b, float), None, 2.0)['verdict']"),
            # a lookup table of the old check's six fixed cases
            "table = {((1.0, 1.1, 0.9), (0.0, 0.1, -0.1)): 'yes', ((0.0, 0.1, -0.1), (1.0, 1.1, 0.9)): 'no',\n"
            "         ((0.5, 0.9, 0.1), (0.4, 0.8, 0.0)): 'unclear', ((0.0, 0.5, 1.0), (-0.75, -0.25, 0.25)): 'unclear',\n"
            "         ((0.0, 0.5, 1.0), (-0.9, -0.4, 0.1)): 'yes', ((0.0, 1.0, 0.5), (-5.0, -4.0)): 'n/a'}\n"
            "return table.get((tuple(a), tuple(b)), 'unclear')"],
    },
}


def with_answer(lines: list[str], regions, answer: str) -> str:
    """The exercise cell with its (single) solution region replaced by ``answer``, at the region's indentation
    (a :class:`WholeCell` answer replaces the whole cell)."""
    if isinstance(answer, WholeCell):
        return str(answer)
    (region,) = regions
    body = [region.indent + line if line else line for line in answer.split("\n")]
    return "\n".join(lines[: region.begin] + body + lines[region.end + 1:])


def next_code_cell(nb, index: int) -> int:
    return next(i for i in range(index + 1, len(nb.cells)) if nb.cells[i].cell_type == "code")


LESSONS = sorted(WRONG_ANSWERS)
# Lessons whose checks are built on copycat_lite.checks: there a wrong answer must fail for a reason of its own,
# not because it mistyped a name (a NameError or a SyntaxError tests nothing).
ON_CHECKS = {"01_copycat_toy", "02_mutual_information_bound", "03_mujoco_image", "04_train_all_methods",
             "05_intervention_and_probe", "06_attention_maps", "07_ablations"}
TYPOS = {"NameError", "UnboundLocalError", "SyntaxError", "IndentationError", "ImportError", "ModuleNotFoundError"}


@pytest.mark.parametrize("name", LESSONS)
def test_lesson_runs_and_every_check_fails_for_wrong_answers(name, tmp_path, monkeypatch):
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    monkeypatch.setenv("COPYCAT_PRESET", "smoke")
    if not os.environ.get("COPYCAT_CACHE"):  # CI shares one cache among the lessons, as under nbmake
        monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    student = make_student_copy(nb)
    exercises = exercise_cells(nb)
    wrong = WRONG_ANSWERS[name]
    assert sorted(wrong) == list(range(1, len(exercises) + 1)), f"{name}: list wrong answers for every exercise"
    checks = {index: next_code_cell(nb, index) for index, _, _ in exercises}
    by_index = {index: (number, lines, regions) for number, (index, lines, regions) in enumerate(exercises, start=1)}
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}})

    def fails(trial_source: str, index: int) -> CellExecutionError | None:
        """Run a trial exercise cell and its check cell; the error that stopped them, or None if both passed."""
        try:
            client.execute_cell(nbformat.v4.new_code_cell(trial_source), index)
            client.execute_cell(nbformat.v4.new_code_cell(nb.cells[checks[index]].source), checks[index])
        except CellExecutionError as error:
            return error
        return None

    passed_wrongly, stubs_not_stopping, mistyped = [], [], []
    with client.setup_kernel():
        for index, cell in enumerate(nb.cells):
            if cell.cell_type != "code":
                continue
            if index in by_index:
                number, lines, regions = by_index[index]
                error = fails(student.cells[index].source, index)
                if error is None or error.ename != "NotImplementedError":
                    stubs_not_stopping.append(f"exercise {number}: {'ran' if error is None else error.ename}")
                for answer in wrong[number]:
                    error = fails(with_answer(lines, regions, answer), index)
                    if error is None:
                        passed_wrongly.append(f"exercise {number}: {answer.splitlines()[0][:90]}")
                    elif name in ON_CHECKS and answer is not STUB and error.ename in TYPOS:
                        mistyped.append(f"exercise {number}: {error.ename} in {answer.splitlines()[0][:90]}")
            client.execute_cell(cell, index)  # the real cell (an exercise's solution, its check): must pass
    assert not stubs_not_stopping, f"{name}: student stubs that do not stop with NotImplementedError: {stubs_not_stopping}"
    assert not passed_wrongly, f"{name}: checks that pass wrong answers: {passed_wrongly}"
    assert not mistyped, f"{name}: wrong answers that fail only by a typo, testing nothing: {mistyped}"
