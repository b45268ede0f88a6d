"""Lesson 05's checks (``notebooks/05_intervention_and_probe.ipynb``): a partial intervention, the change rate
against the threshold."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from ..data import HistoryBatches
from .machinery import (
    _hidden,
    demonstrations,
    expect,
    fail,
    forbidden,
    history_shapes,
    new_rng,
    passed,
    random_frames,
    sizes,
)


@_hidden
def _still_past(history: torch.Tensor, k: int, source: int = 0) -> torch.Tensor:
    out = history.clone()
    for j in range(1, k + 1):
        out[:, j] = history[:, source]
    return out


def _ks(rng: np.random.Generator, frames: list[int]) -> tuple[list[int], list[int]]:
    """A ``k`` in ``0 .. K - 1`` per case (the full intervention, none, and one in between among them), and the
    cases' ``K`` in the same shuffled order."""
    ks = [int(rng.integers(0, f)) for f in frames]
    ks[0], ks[1] = frames[0] - 1, 0
    inner = [i for i, f in enumerate(frames) if f >= 3 and i > 1]
    if inner:
        i = inner[0]
        ks[i] = int(rng.integers(1, frames[i] - 1))
    order = rng.permutation(len(frames))
    return [ks[i] for i in order], [frames[i] for i in order]


def check_still_past(my_still_past: Callable, namespace: dict | None = None, n: int = 10) -> None:
    """Exercise 05·1: frames ``1 .. k`` copies of frame 0, the rest as they are, in a new tensor."""
    rng = new_rng()
    shapes = history_shapes(rng, n, frames=(2, 7))
    ks, frames = _ks(rng, [s[1] for s in shapes])
    shapes = [(b, f, c, h, w) for (b, _, c, h, w), f in zip(shapes, frames)]
    for shape, k in zip(shapes, ks):
        frames_k = shape[1]
        history = random_frames(rng, *shape)
        given = history.clone()
        with forbidden(("copycat_lite.analysis.intervention", "intervene_history"), step="the intervention",
                       namespace=namespace):
            out = my_still_past(given, k)
        case = f"(K = {frames_k} frames, k = {k})"
        expect(isinstance(out, torch.Tensor), f"return a tensor, not {type(out).__name__}")
        expect(torch.equal(given, history), "the history was changed in place: leave the input as it is")
        expect(out.shape == history.shape,
               f"the result must have the history's shape {shape}, yours has {tuple(out.shape)} {case}: K and k "
               "change from case to case, so read K from the history")
        expect(out.untyped_storage().data_ptr() != given.untyped_storage().data_ptr(),
               "the result shares the input's memory (a view, or the input itself): return a new tensor")
        if torch.equal(out, _still_past(history, k)):
            continue
        expect(torch.equal(out[:, 0], history[:, 0]), "frame 0 (o_t) must stay as it is")
        if k > 0:
            expect(not torch.equal(out, _still_past(history, k - 1)),
                   f"one frame too few was replaced {case}: frames 1 .. k, k frames, the k-th included")
            expect(not torch.equal(out, _still_past(history, k, source=-1)),
                   "the frames are copies of the oldest frame: frames 1 .. k become copies of frame 0 (o_t)")
        if k < frames_k - 1:
            expect(not torch.equal(out, _still_past(history, k + 1)),
                   f"one frame too many was replaced {case}: frames 1 .. k become copies, frame k + 1 stays")
        for j in range(1, frames_k):
            if j <= k:
                expect(torch.equal(out[:, j], history[:, 0]), f"frame {j} must be a copy of frame 0 {case}")
            else:
                expect(torch.equal(out[:, j], history[:, j]), f"frame {j} must stay as it is {case}")
        fail("frames 1 .. k must be copies of frame 0, the others as they are")
    passed(f"{n} random histories (K from 2 to 7 frames, k from 0 to K - 1): a new tensor, the input untouched")


# ---------------------------------------------------------------------------------------------
# Exercise 05·2: the change rate against the threshold

class _LinearPolicy:
    """A stand-in policy: ``act(h) = tanh(w . h)`` per action dimension, each row on its own (in float64 and
    rounded, so that a state's action is the same whichever batch it comes in). ``frames`` limits what it reads."""

    def __init__(self, rng: np.random.Generator, shape: tuple[int, int, int, int], action_dim: int, frames: int):
        k, c, h, w = shape
        weights = rng.normal(0, 1, (action_dim, k, c, h, w))
        weights[:, frames:] = 0.0  # frames == 1: reads o_t alone, the intervention never moves it
        self.weights = torch.from_numpy(weights * 3.0 / np.sqrt(c * h * w))

    def act(self, history: torch.Tensor) -> np.ndarray:
        x = history.detach().to(torch.float64)[:, None]  # (B, 1, K, C, H, W)
        score = (x * self.weights[None]).sum(dim=(2, 3, 4, 5)) - 0.5 * self.weights.sum(dim=(1, 2, 3, 4))
        return np.round(torch.tanh(score).numpy(), 6).astype(np.float32)


def _random_batches(rng: np.random.Generator) -> HistoryBatches:
    frames, channels, size = int(rng.integers(2, 6)), int(rng.integers(1, 4)), int(rng.integers(3, 7))
    lengths = [int(v) for v in rng.integers(8, 160, int(rng.integers(2, 9)))]
    images = rng.integers(0, 256, (sum(lengths), size, size, channels), dtype=np.uint8)
    demos = demonstrations(rng.uniform(-1, 1, (sum(lengths), 1)), lengths, images)
    return HistoryBatches(demos, frames, first_timestep=int(rng.integers(0, 3)))


@_hidden
def _distances(policy, batches: HistoryBatches, norm: str = "l2", first_batch: bool = False) -> np.ndarray:
    rows = batches.rows[:512] if first_batch else batches.rows
    out = []
    for start in range(0, len(rows), 97):
        history = batches.batch(rows[start:start + 97]).history
        still = torch.stack([history[:, 0]] * history.shape[1], dim=1)
        change = policy.act(still).astype(np.float64) - policy.act(history).astype(np.float64)
        out.append({"l2": np.sqrt(np.sum(change ** 2, axis=1)), "l1": np.sum(np.abs(change), axis=1),
                    "max": np.max(np.abs(change), axis=1), "squared": np.sum(change ** 2, axis=1),
                    "first": np.abs(change[:, 0])}[norm])
    return np.concatenate(out)


def _thresholds(rng: np.random.Generator, d: np.ndarray) -> np.ndarray:
    """0, and values half-way between distances (no state sits on a threshold), in a random order."""
    levels = np.unique(d)
    middles = ((levels[:-1] + levels[1:]) / 2)[np.diff(levels) > 1e-4]  # far from every state's distance
    if len(middles) == 0:
        middles = np.array([float(levels[-1]) + 1.0])
    picks = rng.choice(middles, min(len(middles), int(rng.integers(3, 9))), replace=False)
    extra = [float(levels[-1]) * 2 + 0.1, float(rng.uniform(0.01, 0.5))]
    return rng.permutation(np.concatenate([[0.0], picks, extra]))


def _rates(d: np.ndarray, thresholds, strict: bool = True) -> np.ndarray:
    return np.array([np.mean(d > t) if strict else np.mean(d >= t) for t in thresholds])


def check_change_rates(my_change_rates: Callable, namespace: dict | None = None, n: int = 5) -> None:
    """Exercise 05·2: for each threshold, the share of the served states whose action moves by more than it."""
    rng = new_rng()
    cases = []
    for i, dim in enumerate(sizes(rng, 1, 3, n)):
        batches = _random_batches(rng)
        shape = tuple(batches.batch(batches.rows[:1]).history.shape[1:])
        reads = 1 if i == 0 else int(rng.integers(2, shape[0] + 1))  # the first reads o_t alone: it never moves
        if i == 1 and len(batches) <= 512:  # one case with more states than one batch of 512
            while len(batches) <= 512:
                batches = _random_batches(rng)
            shape = tuple(batches.batch(batches.rows[:1]).history.shape[1:])
            reads = int(rng.integers(2, shape[0] + 1))
        cases.append((_LinearPolicy(rng, shape, dim, reads), batches))
    rng.shuffle(cases)
    for policy, batches in cases:
        d = _distances(policy, batches)
        thresholds = _thresholds(rng, d)
        given = [float(t) for t in thresholds] if rng.integers(2) else thresholds.copy()
        with forbidden(("copycat_lite.analysis.intervention", "intervention_distances"),
                       ("copycat_lite.analysis.intervention", "continuous_intervention_change"),
                       ("copycat_lite.analysis.intervention", "actions_before_and_after"),
                       step="counting the states the intervention moves", namespace=namespace):
            out = my_change_rates(policy, batches, given)
        try:
            out = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError):
            fail(f"return an array of shares, one per threshold, not {type(out).__name__}")
        expect(out.shape == (len(thresholds),), f"one share per threshold: {len(thresholds)} thresholds here, "
                                                f"your result has shape {out.shape}")
        expected = _rates(d, thresholds)
        if np.allclose(out, expected, rtol=0, atol=1e-12):
            continue
        expect(not np.allclose(out, expected * len(d)), "that is a count of states: return the share, the count "
                                                        "divided by the number of states")
        expect(np.all((out >= 0) & (out <= 1)), "a share lies between 0 and 1")
        order = np.argsort(thresholds)
        expect(not np.allclose(out, expected[order]) or np.array_equal(order, np.arange(len(order))),
               "the shares are not in the thresholds' order: one share per threshold, in the order given")
        slips = {
            "a state whose action does not move at all counts: count the states whose action moves by MORE than "
            "the threshold (d > τ, strictly), so at threshold 0 a still state does not count":
                _rates(d, thresholds, strict=False),
            "only the first batch of states is counted: count every state the batches serve, batch after batch":
                _rates(_distances(policy, batches, first_batch=True), thresholds),
            "that is the squared distance: d is the Euclidean norm ||π(do(h)) - π(h)||, the square root":
                _rates(_distances(policy, batches, "squared"), thresholds),
            "the distance is the Euclidean norm over the action dimensions, not the sum of absolute changes":
                _rates(_distances(policy, batches, "l1"), thresholds),
            "the distance is the Euclidean norm over the action dimensions, not the largest change":
                _rates(_distances(policy, batches, "max"), thresholds),
            "only the first action dimension is read: d is the norm over all the action's dimensions":
                _rates(_distances(policy, batches, "first"), thresholds),
        }
        for message, wrong in slips.items():
            expect(not np.allclose(out, wrong, rtol=0, atol=1e-12), message)
        fail("for each threshold τ, the share of the served states with ||π(do(h)) - π(h)|| > τ, actions from the "
             "policy's act, do(h) every frame replaced by frame 0")
    passed(f"{n} random stand-in policies and demonstration sets (1 to 3 action dimensions, up to "
           f"{max(len(b) for _, b in cases)} states, one policy that reads o_t alone)")


# ---------------------------------------------------------------------------------------------
# Exercise 05·3: a feature that leaks the previous action

LEAK_NOISE = 0.05  # the exercise's noise: a standard deviation, in action units
_PROBE = "copycat_lite.analysis.probe"


def check_leak_previous_action(my_leak: Callable, namespace: dict | None = None, n: int = 5, leaky_score=None,
                               honest_score=None) -> None:
    """Exercise 05·3: ``my_leak(features, prev_action, rng)`` appends a_(t-1) plus N(0, 0.05²) noise as new columns.

    Random features (N rows, F columns) and previous actions (A dimensions), sizes drawn anew; the noise is judged
    by its statistics (its mean and standard deviation over the rows), not by its draws. With ``leaky_score`` and
    ``honest_score`` (the probes' scores on the lesson's own features) it also checks that the leaky feature is the
    easier one to probe, on the same validation rows.
    """
    rng = new_rng()
    for rows, width, dim in zip(sizes(rng, 1500, 4000, n), sizes(rng, 1, 40, n), sizes(rng, 1, 3, n)):
        features = rng.normal(0, 1, (rows, width)).astype(np.float32)
        prev = rng.uniform(-1, 1, (rows, dim)).astype(np.float32)
        given = features.copy(), prev.copy()
        with forbidden((_PROBE, "frozen_outputs"), (_PROBE, "probe_targets"), (_PROBE, "probe_model"),
                       (_PROBE, "probe_scores"), step="appending the previous action to the features",
                       namespace=namespace):
            out = my_leak(given[0], given[1], np.random.default_rng(int(rng.integers(2**31))))
        expect(np.array_equal(given[0], features) and np.array_equal(given[1], prev),
               "an input was changed in place: leave the features and the previous actions as they are")
        try:
            out = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError):
            fail(f"return an array of shape (N, F + A), not {type(out).__name__}")
        shape = (rows, width + dim)
        expect(out.shape == shape, f"for N = {rows} rows, F = {width} feature columns and an action of A = {dim} "
                                   f"dimensions the leaky features have shape (N, F + A) = {shape}, yours "
                                   f"{out.shape}: N, F and A change from case to case, so read them from the inputs")
        if np.allclose(out[:, :dim], prev, atol=0.3) and not np.allclose(out[:, :width], features):
            fail("the previous action comes first: append it after the feature's own columns")
        expect(np.allclose(out[:, :width], features, rtol=0, atol=1e-6),
               "the feature's own columns must stay as they are, first, and the previous action's after them")
        noise = out[:, width:] - prev
        with np.errstate(invalid="ignore", divide="ignore"):  # a constant column has no correlation: nan
            track = [np.corrcoef(out[:, width + j], prev[:, j])[0, 1] for j in range(dim)]
        expect(all(np.isfinite(c) and c > 0.5 for c in track),
               "the new columns do not follow the previous action: append a_(t-1) itself (the array given as "
               "prev_action), plus a little noise")
        std = noise.std(axis=0)
        expect(np.all(std > 0.5 * LEAK_NOISE), "the new columns are a_(t-1) without noise (or with almost none): add "
                                               "Gaussian noise of standard deviation 0.05")
        expect(not np.all(np.abs(std - np.sqrt(LEAK_NOISE)) < 0.03),
               "that noise has variance 0.05: the exercise's 0.05 is its standard deviation")
        expect(np.all(np.abs(std - LEAK_NOISE) < 0.2 * LEAK_NOISE),
               f"the noise's standard deviation should be 0.05; measured over the rows of each new column it is "
               f"{', '.join(f'{v:.3g}' for v in std)}")
        expect(np.all(np.abs(noise.mean(axis=0)) < 5 * LEAK_NOISE / np.sqrt(rows)),
               "the noise is not centred on zero: a_(t-1) plus noise of mean 0")
        if dim > 1:
            expect(np.max(np.abs(np.corrcoef(noise.T) - np.eye(dim))) < 0.2,
                   "the noise is the same in every action dimension: draw it anew for each entry")
    if leaky_score is not None and honest_score is not None:
        expect(leaky_score.val_rows == honest_score.val_rows,
               "probe the same validation rows as the honest feature's probe")
        expect(leaky_score.normalised_mse < honest_score.normalised_mse,
               "the probe of a feature that contains a_(t-1) must find it more easily than the honest feature's probe "
               "does: probe the leaky features of both splits, with a_(t-1) as the target")
    passed(f"{n} random sets of features (1500 to 4000 rows, up to 40 columns, 1 to 3 action dimensions): "
           "a_(t-1) appended with noise of std 0.05, the inputs untouched"
           + ("; and the leaky feature is the easier to probe" if leaky_score is not None else ""))
