"""Lesson 01's checks (``notebooks/01_copycat_toy.ipynb``): BCOH's input, OURS's forward, target and loss,
the intervention, the copycat predictor's MSE."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch

from ..data import Batch
from ..methods.ours import ResidualActionPrediction
from .machinery import (
    _close,
    _frame_name,
    _hidden,
    demonstrations,
    expect,
    fail,
    forbidden,
    history_shapes,
    new_rng,
    passed,
    random_actions,
    random_frames,
    seeded,
    sizes,
)

# =============================================================================================
# Lesson 01: BCOH's input, OURS's forward, target and loss, the intervention, the copycat MSE

def _ours_model(rng: np.random.Generator, frames: int, channels: int) -> ResidualActionPrediction:
    size, action_dim = int(rng.choice([8, 12, 16])), int(rng.integers(1, 4))
    return seeded(rng, lambda: ResidualActionPrediction(
        history_frames=frames, action_dim=action_dim, image_size=size, feature_dim=int(rng.integers(4, 17)),
        channels=channels, head_hidden=int(rng.choice([0, 8])), memory_final_relu=bool(rng.integers(2))))


def _ours_cases(rng: np.random.Generator, n: int = 4):
    """``n`` (model, history) pairs: small OURS models of random sizes and a batch for each."""
    cases = []
    for batch, frames, channels in zip(sizes(rng, 2, 6, n), sizes(rng, 2, 5, n), sizes(rng, 1, 3, n)):
        model = _ours_model(rng, frames, channels)
        size = model.policy_encoder.image_size
        cases.append((model, random_frames(rng, batch, frames, channels, size, size)))
    return cases


# everything of OURS's that runs its forward (model(h) is forward, the probes' features are m_t)
_OURS_FORWARD = tuple((ResidualActionPrediction, name) for name in ("streams", "forward", "memory_feature", "features"))


@_hidden
def _stacked(history: torch.Tensor) -> torch.Tensor:
    """``(B, K, C, H, W)`` -> ``(B, K*C, H, W)``: frame 0's channels, then frame 1's, ..."""
    return torch.cat([history[:, k] for k in range(history.shape[1])], dim=1)


@_hidden
def _streams(model, history, stop_gradient=True, policy_frame=0, policy_first=True, residual_from="memory"):
    """OURS's (action, residual); the keyword arguments give the likely slips, for the messages."""
    memory = model.memory_encoder(_stacked(history))
    policy = model.policy_encoder(history[:, policy_frame])
    read = memory.detach() if stop_gradient else memory
    fused = torch.cat([policy, read] if policy_first else [read, policy], dim=1)
    return model.policy_head(fused), model.residual_head(memory if residual_from == "memory" else policy)


def _gradients(model, scalar: torch.Tensor, keep: bool = False) -> dict[str, list[torch.Tensor]]:
    """The gradient of ``scalar`` in each part of an OURS model (zeros where none arrives)."""
    model.zero_grad()
    scalar.backward(retain_graph=keep)
    parts = ("memory_encoder", "residual_head", "policy_encoder", "policy_head")
    grads = {part: [p.grad.clone() if p.grad is not None else torch.zeros_like(p)
                    for p in getattr(model, part).parameters()] for part in parts}
    model.zero_grad()
    return grads


def check_stack(my_stack: Callable, namespace: dict | None = None, n: int = 8) -> None:
    """Exercise 01·1: the frames of a history side by side on the channels, o_t first."""
    rng = new_rng()
    for shape in history_shapes(rng, n):
        b, k, c, h, w = shape
        history = random_frames(rng, *shape)
        given = history.clone()
        with forbidden(("copycat_lite.methods.networks", "stack_frames"),
                       step="stacking the frames on the channels", namespace=namespace):
            out = my_stack(given)
        expect(isinstance(out, torch.Tensor), f"return a tensor, not {type(out).__name__}")
        expect(torch.equal(given, history), "the history was changed in place: leave the input as it is")
        expect(out.shape == (b, k * c, h, w),
               f"a history of shape (B, K, C, H, W) = {shape} stacks to (B, K*C, H, W) = {(b, k * c, h, w)}, "
               f"yours has shape {tuple(out.shape)}: K, C, H and W change from case to case, so read them "
               "from the history's shape")
        if torch.equal(out, _stacked(history)):
            continue
        expect(not torch.equal(out, _stacked(history.flip(1))),
               "the frames are in the wrong order: o_t (frame 0) must come first, then o_(t-1), ...")
        expect(not torch.equal(out, history.transpose(1, 2).flatten(1, 2)),
               "the channels are interleaved across frames: keep each frame's C channels together, "
               "frame after frame")
        for frame in range(k):
            expect(torch.equal(out[:, frame * c:(frame + 1) * c], history[:, frame]),
                   f"channels {frame * c}..{(frame + 1) * c - 1} must hold frame {frame} ({_frame_name(frame)}), "
                   f"all C = {c} of its channels in order")
        fail("the stack differs from the frames side by side on the channels")
    passed(f"{n} random histories (K from 2 to 6 frames, 1 to 4 channels) stacked o_t first")


def compare_streams(model, history, out, stop_gradient: bool, residual_message: str, residual_fail: str,
                    gradient_message: str, other_gradients: str = "") -> None:
    """The checks of a two-stream forward (lesson 01's OURS, lesson 07's OURS without the stop-gradient): the pair,
    the shapes, the values against the hidden streams (with the likely slips named), then the gradient each output
    sends to each part. ``gradient_message``: what it means when the action's gradient to the memory encoder is
    not the hidden streams'; ``other_gradients``: appended to the message for any other part (``{output}`` is
    filled in)."""
    expect(isinstance(out, (tuple, list)) and len(out) == 2, "return the pair (action, residual)")
    action, residual = out
    ref_action, ref_residual = _streams(model, history, stop_gradient=stop_gradient)
    expect(not (_close(action, ref_residual) and _close(residual, ref_action)),
           "the pair is the wrong way round: return (action, residual)")
    for name, value, ref in (("action", action, ref_action), ("residual", residual, ref_residual)):
        expect(isinstance(value, torch.Tensor) and value.shape == ref.shape,
               f"the {name} must be a tensor of shape (B, A) = {tuple(ref.shape)} for this batch, got "
               f"{tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__}")
    if not _close(residual, ref_residual):
        expect(not _close(residual, _streams(model, history, residual_from="policy")[1]), residual_message)
        fail(residual_fail)
    if not _close(action, ref_action):
        expect(not _close(action, _streams(model, history, policy_first=False)[0]),
               "the policy head reads [policy feature, m_t] in that order: the policy feature first")
        expect(not _close(action, _streams(model, history, policy_frame=-1)[0]),
               "the policy stream reads the oldest frame: it reads the current frame o_t (frame 0) alone")
        fail("the action must be the policy head on [policy encoder of o_t, m_t], concatenated on dimension 1")
    expect(action.requires_grad and residual.requires_grad,
           "the outputs carry no gradient: compute them with the model's parts, in torch, without no_grad")
    for output, mine, ref in (("action", action, ref_action), ("residual", residual, ref_residual)):
        mine_grads, ref_grads = _gradients(model, mine.sum(), keep=True), _gradients(model, ref.sum(), keep=True)
        for part in mine_grads:
            if not all(torch.allclose(x, y, rtol=1e-4, atol=1e-6) for x, y in zip(mine_grads[part], ref_grads[part])):
                expect((output, part) != ("action", "memory_encoder"), gradient_message)
                fail(f"the {output} has the right value but sends other gradients to the {part.replace('_', ' ')}"
                     + other_gradients.format(output=output))


def check_ours_forward(my_ours_forward: Callable, namespace: dict | None = None, n: int = 4) -> None:
    """Exercise 01·2: OURS's two streams, with the stop-gradient between them."""
    rng = new_rng()
    for model, history in _ours_cases(rng, n):
        with forbidden(*_OURS_FORWARD, step="OURS's forward (its two streams)", namespace=namespace):
            out = my_ours_forward(model, history.clone())
        compare_streams(model, history, out, stop_gradient=True,
                        residual_message="the residual is predicted from the policy feature: the residual head reads "
                                         "m_t, the memory encoder's feature of the whole stacked history",
                        residual_fail="the residual must be the residual head on m_t, the memory encoder's feature of "
                                      "the stacked history (all K frames, o_t first)",
                        gradient_message="the action's gradient reaches the memory encoder: the policy head must read "
                                         "m_t through a stop-gradient",
                        other_gradients=": the {output} must be trained through its own stream only")
    passed(f"{n} random OURS models (K, channels, action and image sizes drawn anew), and the action's gradient "
           "stops before m_t")


@_hidden
def _residual(action: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor:
    return torch.sub(action, prev_action)


def check_residual_target(my_residual_target: Callable, namespace: dict | None = None, n: int = 8) -> None:
    """Exercise 01·3: the memory stream's target, the action's change in one step."""
    rng = new_rng()
    for batch, dim in zip(sizes(rng, 1, 7, n), sizes(rng, 1, 4, n)):
        action, prev = random_actions(rng, batch, dim), random_actions(rng, batch, dim)
        prev[: max(batch // 3, 1)] = 0.0  # an episode start: a_(t-1) = 0
        given = action.clone(), prev.clone()
        with forbidden(("copycat_lite.methods.ours", "residual_target"), (ResidualActionPrediction, "memory_targets"),
                       step="the residual target", namespace=namespace):
            out = my_residual_target(*given)
        expect(isinstance(out, torch.Tensor), f"return a tensor, not {type(out).__name__}")
        expect(torch.equal(given[0], action) and torch.equal(given[1], prev),
               "an input was changed in place: leave a_t and a_(t-1) as they are")
        expect(out.shape == action.shape, f"keep the (batch, action) shape: {tuple(action.shape)} here, "
                                          f"yours is {tuple(out.shape)}")
        expected = _residual(action, prev)
        if _close(out, expected):
            continue
        expect(not _close(out, -expected), "the sign is the wrong way round: r_t = a_t - a_(t-1), the current "
                                           "action minus the previous one")
        expect(not _close(out, expected.abs()), "the change keeps its sign: braking harder is a negative change")
        expect(not _close(out, action), "that is a_t itself: the target is how much the action changed")
        fail("the target must be r_t = a_t - a_(t-1), element by element")
    passed(f"{n} random batches (1 to 7 rows, 1 to 4 action dimensions)")


@_hidden
def _ours_loss(model, batch, target="residual", terms=("residual", "action"), stop_gradient=True, reduce="mean"):
    action, residual = _streams(model, batch.history, stop_gradient=stop_gradient)
    goal = _residual(batch.action, batch.prev_action) if target == "residual" else batch.action
    error = getattr(torch, reduce)
    parts = {"residual": error((residual - goal) ** 2), "action": error((action - batch.action) ** 2)}
    return sum(parts[t] for t in terms)


def check_ours_loss(my_ours_loss: Callable, namespace: dict | None = None, n: int = 4) -> None:
    """Exercise 01·4: OURS's loss, the residual's MSE plus the action's."""
    rng = new_rng()
    for model, history in _ours_cases(rng, n):
        b, a = len(history), model.action_dim
        batch = Batch(history, random_actions(rng, b, a), random_actions(rng, b, a), torch.arange(b))
        with forbidden(*_OURS_FORWARD, (ResidualActionPrediction, "loss"),
                       (ResidualActionPrediction, "memory_targets"),
                       ("copycat_lite.methods.ours", "residual_target"), step="OURS's loss", namespace=namespace):
            mine = my_ours_loss(model, Batch(*(t.clone() for t in batch)))
        expect(isinstance(mine, torch.Tensor) and mine.shape == (),
               "return one scalar tensor (0-dimensional): the sum of the two mean squared errors")
        expect(mine.requires_grad, "the loss carries no gradient: compute it with torch from the model's outputs "
                                   "(no .item(), numpy or constants)")
        expected = _ours_loss(model, batch)
        if not _close(mine, expected, rtol=1e-5, atol=1e-7):
            slips = {"only the residual's error is there: add the action's MSE against a_t":
                         {"terms": ("residual",)},
                     "only the action's error is there: add the residual's MSE against the residual target":
                         {"terms": ("action",)},
                     "the memory stream's target is the change a_t - a_(t-1), not a_t": {"target": "action"},
                     "the squared errors are summed: average them (over the batch and the action dimensions)":
                         {"reduce": "sum"}}
            for message, slip in slips.items():
                expect(not _close(mine, _ours_loss(model, batch, **slip), rtol=1e-5, atol=1e-7), message)
            fail("the loss must be MSE(residual, a_t - a_(t-1)) + MSE(action, a_t), each a mean over the batch "
                 "and the action dimensions")
        mine_grads, ref_grads = _gradients(model, mine), _gradients(model, expected)
        for part, mine_part in mine_grads.items():
            if not all(torch.allclose(x, y, rtol=1e-4, atol=1e-6) for x, y in zip(mine_part, ref_grads[part])):
                expect(part != "memory_encoder", "the action loss reaches the memory encoder: the policy head "
                                                 "must read m_t through a stop-gradient")
                fail(f"the loss has the right value but sends other gradients to the {part.replace('_', ' ')}")
    passed(f"{n} random OURS models and batches: the right value, and the memory encoder learns from the "
           "residual alone")


@_hidden
def _intervened(history: torch.Tensor) -> torch.Tensor:
    return torch.stack([history[:, 0]] * history.shape[1], dim=1)


def check_intervention(my_intervention: Callable, namespace: dict | None = None, n: int = 8) -> None:
    """Exercise 01·5: do(history), every frame replaced by the current one, in a new tensor."""
    rng = new_rng()
    for shape in history_shapes(rng, n):
        history = random_frames(rng, *shape)
        given = history.clone()
        with forbidden(("copycat_lite.analysis.intervention", "intervene_history"), step="the intervention",
                       namespace=namespace):
            out = my_intervention(given)
        expect(isinstance(out, torch.Tensor), f"return a tensor, not {type(out).__name__}")
        expect(torch.equal(given, history), "the history was changed in place: leave the input as it is")
        expect(out.shape == history.shape,
               f"the result must have the history's shape {shape}, yours has {tuple(out.shape)}: K (here "
               f"{shape[1]}) changes from case to case, so read it from the history")
        expect(out.dtype == history.dtype, f"keep the history's dtype ({history.dtype})")
        expect(not torch.equal(out, history), "the history is unchanged: every frame must become a copy of o_t")
        expect(not torch.equal(out, history[:, -1:].expand_as(history)),
               "every frame is a copy of the oldest frame: do(history) repeats the current frame o_t (frame 0)")
        for frame in range(shape[1]):
            expect(torch.equal(out[:, frame], history[:, 0]),
                   f"frame {frame} must be a copy of the current frame o_t (frame 0)")
        expect(torch.equal(out, _intervened(history)), "the result must be the current frame, K times")
        expect(out.untyped_storage().data_ptr() != given.untyped_storage().data_ptr(),
               "the result shares the input's memory (a view): return a new tensor")
    passed(f"{n} random histories (K from 2 to 6 frames): every frame o_t, a new tensor, the input untouched")


def _random_demonstrations(rng: np.random.Generator, action_dim: int, takeover: int):
    lengths = [int(v) for v in rng.integers(takeover + 2, takeover + 12, int(rng.integers(2, 5)))]
    return demonstrations(np.cumsum(rng.normal(0, 0.2, (sum(lengths), action_dim)), axis=0), lengths)


@_hidden
def _copycat_mse(demos, takeover_step: int) -> float:
    rows = demos.timesteps >= takeover_step
    return float(np.mean((demos.actions[rows] - demos.prev_actions[rows]) ** 2))


def check_copycat_mse(my_copycat_mse: Callable, settings, namespace: dict | None = None, n: int = 6) -> None:
    """Exercise 01·6: the validation MSE of predicting a_t by a_(t-1), from the takeover step on.

    ``settings`` is the lesson's; each case passes a copy with another ``takeover_step``.
    """
    rng = new_rng()
    for dim, takeover in zip(sizes(rng, 1, 3, n), sizes(rng, 1, 8, n)):
        demos = _random_demonstrations(rng, dim, takeover)
        case_settings = dataclasses.replace(settings, takeover_step=takeover)
        with forbidden(("copycat_lite.analysis.action_change", "repeat_baseline"),
                       ("copycat_lite.methods.ours", "residual_target"),
                       step="the copycat predictor's error", namespace=namespace):
            out = my_copycat_mse(demos, case_settings)
        expect(isinstance(out, float), f"return a Python float (float(...)), not {type(out).__name__}")
        if np.isclose(out, _copycat_mse(demos, takeover), rtol=1e-5, atol=1e-9):
            continue
        change = demos.actions - demos.prev_actions
        inside, after = demos.timesteps >= takeover, demos.timesteps > takeover
        slips = {
            "rows before the takeover step are counted: keep the rows with timesteps >= takeover_step":
                np.mean(change ** 2),
            "the rows at the takeover step itself are left out: keep timesteps >= takeover_step":
                np.mean(change[after] ** 2),
            "that is the mean absolute difference: square the differences": np.mean(np.abs(change[inside])),
            "that is the mean of a_t squared: the copycat predictor's error is a_t - a_(t-1)":
                np.mean(demos.actions[inside] ** 2),
        }
        if dim > 1:
            slips["the squared errors are summed over the action dimensions: average over rows and dimensions"] = \
                np.mean(np.sum(change[inside] ** 2, axis=1))
        for message, wrong in slips.items():
            expect(not np.isclose(out, wrong, rtol=1e-5, atol=1e-9), message)
        fail("the MSE must average (a_t - a_(t-1))^2 over the rows with timesteps >= takeover_step and over the "
             "action dimensions; the takeover step changes from case to case, so read it from the settings")
    passed(f"{n} random demonstration sets (takeover steps from 1 to 8, 1 to 3 action dimensions)")
