"""Lesson 06's checks (``notebooks/06_attention_maps.ipynb``): the throttle score's Grad-CAM and its share on the
lead car, an untrained model's lead-car attribution, attribution in a box."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F

from .machinery import _hidden, expect, fail, forbidden, new_rng, passed, random_frames, rule_out, seeded, sizes

_ATTENTION, _LEAD = "copycat_lite.analysis.attention", "copycat_lite.analysis.lead"


def _random_boxes(rng: np.random.Generator, count: int, height: int, width: int) -> np.ndarray:
    """``count`` boolean masks, each one rectangle of random size and place (the lead car's stand-in)."""
    masks = np.zeros((count, height, width), bool)
    for mask in masks:
        h, w = int(rng.integers(1, height // 2 + 1)), int(rng.integers(1, width // 2 + 1))
        top, left = int(rng.integers(0, height - h + 1)), int(rng.integers(0, width - w + 1))
        mask[top:top + h, left:left + w] = True
    return masks


# ---------------------------------------------------------------------------------------------
# Exercise 06·1: the other sign

@_hidden
def _grad_cam(model, history: torch.Tensor, score: str | int = 0, relu: bool = True) -> np.ndarray:
    """Grad-CAM at the encoder's rectified last convolution, by a forward hook: ``(B, H, W)`` at the frame's size."""
    seen = {}
    hook = model.encoder.gradcam_layer.register_forward_hook(lambda module, inputs, output: seen.update(a=output))
    was_training = model.training
    model.eval()
    try:
        action = model(history)
    finally:
        hook.remove()
        model.train(was_training)
    y = {"brake": -action[:, 0], "norm": torch.linalg.vector_norm(action, dim=1)}.get(score)
    y = action[:, int(score)] if y is None else y
    gradient, = torch.autograd.grad(y.sum(), seen["a"])
    cam = (gradient.mean(dim=(2, 3), keepdim=True) * seen["a"]).sum(dim=1, keepdim=True)
    cam = cam.clamp(min=0) if relu else cam
    return F.interpolate(cam, size=tuple(history.shape[-2:]), mode="bilinear")[:, 0].detach().numpy()


def _shares(maps: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """Each map's share of its positive mass inside its mask (one mask, or one per map); nan without any."""
    positive = np.clip(np.asarray(maps, np.float64), 0, None)
    total, inside = positive.sum(axis=(1, 2)), (positive * masks).sum(axis=(1, 2))
    return np.where(total > 0, inside / np.where(total > 0, total, 1.0), np.nan)


def _bcoh(rng: np.random.Generator, frames: int):
    from ..methods import make_method

    size, dim = int(rng.choice([12, 16, 20])), int(rng.integers(1, 4))
    return seeded(rng, lambda: make_method("BCOH", history_frames=frames, action_dim=dim, image_size=size,
                                           feature_dim=int(rng.integers(4, 17)))), size, dim


def _with_empty_maps(model, history: torch.Tensor) -> None:
    """Switch every feature of the model off but one, and that one on for about half the histories only: the
    other half get no gradient at all, so their maps are empty (a share of nothing, nan)."""
    linear = model.encoder.fc[1]
    seen = {}
    hook = linear.register_forward_hook(lambda module, inputs, output: seen.update(z=output))
    with torch.no_grad():
        model.eval()
        model(history)
        hook.remove()
        z = seen["z"]
        j = int(torch.argmax(z.std(dim=0)))
        values = torch.sort(z[:, j]).values
        k = len(values) // 2
        own = float(linear.bias[j]) - float((values[k - 1] + values[k]) / 2)
        linear.bias[:] = -1e3
        linear.bias[j] = own
    model.train()


def _same_maps(a, b) -> bool:
    scale = max(float(np.abs(b).max()), 1e-12)
    return a.shape == b.shape and np.allclose(a, b, rtol=1e-4, atol=1e-5 * scale)


def check_throttle_attribution(my_throttle_attribution: Callable, namespace: dict | None = None, n: int = 3) -> None:
    """Exercise 06·1: ``(maps, share)``: a model's Grad-CAM of the throttle score ``+a_t[0]`` and the mean share of
    each non-empty map inside its mask."""
    rng = new_rng()
    for case, (batch, frames) in enumerate(zip(sizes(rng, 3, 8, n), sizes(rng, 2, 4, n))):
        for _ in range(200):  # maps not all empty; in the first case, some empty and some not (with 20 tries a CI
            # run once let the "empty map counts" slip through, likely because no draw gave an empty map)
            model, size, dim = _bcoh(rng, frames)
            history = random_frames(rng, batch, frames, 3, size, size)
            if case == 0:
                _with_empty_maps(model, history)
            found = (_grad_cam(model, history, 0) > 0).any(axis=(1, 2))
            if found.any() and (case != 0 or not found.all()):
                break
        masks = _random_boxes(rng, batch, size, size)
        given = history.clone(), masks.copy()
        with forbidden((_LEAD, "lead_attribution"), step="the throttle's share on the lead car", namespace=namespace):
            out = my_throttle_attribution(model, given[0], given[1])
        expect(torch.equal(given[0], history) and np.array_equal(given[1], masks),
               "the history or the masks were changed in place: leave them as they are")
        expect(isinstance(out, (tuple, list)) and len(out) == 2, "return the pair (maps, share)")
        maps, share = out
        maps = np.asarray(maps.detach() if isinstance(maps, torch.Tensor) else maps, np.float64)
        expect(maps.shape == masks.shape, f"one map per frame, each of the frame's size: (B, H, W) = {masks.shape} "
                                          f"here, yours has shape {maps.shape}")
        expected = _grad_cam(model, history, 0)
        if not _same_maps(maps, expected):
            slips = {"these are the braking score's maps (-a_t): the throttle score is +a_t, action dimension 0":
                         _grad_cam(model, history, "brake"),
                     "these are the maps of the action's norm: the throttle score is +a_t, action dimension 0":
                         _grad_cam(model, history, "norm"),
                     "the negative attribution is kept: Grad-CAM keeps only evidence for the score (its ReLU)":
                         _grad_cam(model, history, 0, relu=False)}
            for d in range(1, dim):
                slips[f"that is action dimension {d}: the throttle score is dimension 0"] = _grad_cam(model, history, d)
            for message, wrong in slips.items():
                expect(not _same_maps(maps, wrong), message)
            fail("the maps must be the model's Grad-CAM of a_t[0] at its encoder's last layer, on these histories")
        every = _shares(expected, masks)
        right = float(np.mean(every[np.isfinite(every)])) if np.isfinite(every).any() else float("nan")
        try:
            share = float(share)
        except (TypeError, ValueError):
            fail(f"the share must be one number, not {type(share).__name__}")
        if np.isnan(right):
            expect(np.isnan(share), "every map is empty here: the share is undefined, nan")
            continue
        if abs(share - right) < 1e-6:
            continue
        positive = np.clip(expected, 0, None)
        slips = {"an empty map counts as a share of 0: leave the maps without positive mass out":
                     float(np.mean(np.nan_to_num(every))),
                 "that is the masks' share of the frame (the chance level), not the maps' share inside them":
                     float(np.mean(masks)),
                 "that is the share of all the maps' mass together: average each map's own share":
                     float((positive * masks).sum() / positive.sum())}
        rule_out(slips, share, right, apart=1e-9, same=1e-6)
        fail("the share must be the mean, over the maps with any positive mass, of each map's positive mass inside "
             "its mask over its whole positive mass")
    passed(f"{n} random BCOH models (history of 2 to 4 frames, 12 to 20 px, 1 to 3 action dimensions) and masks: the "
           "throttle's maps and their mean share inside the masks")


# ---------------------------------------------------------------------------------------------
# Exercise 06·2: a randomised model

def _same_entry(mine, right) -> bool:
    """One entry of the lead-car measure's dict: both None, or both numbers and close."""
    return (right is None and mine is None) or (
        right is not None and mine is not None and bool(np.isclose(mine, right, rtol=1e-5, atol=1e-9)))


def check_untrained_attribution(my_untrained_attribution: Callable, world, frames, rows,
                                namespace: dict | None = None, n: int = 2) -> None:
    """Exercise 06·2: ``(model, found)``: a BCOH built right after ``torch.manual_seed(seed)``, never trained, and its
    lead-car attribution of the braking score on ``rows``.

    The exercise is to call the package's builder and its lead-car measure on purpose: they stay allowed; the
    check builds the same model itself and measures it on other seeds and rows.
    """
    from ..analysis import lead

    rng = new_rng()
    rows = np.asarray(rows)
    for _ in range(n):
        seed = int(rng.integers(2, 2**31))
        some = np.sort(rng.choice(rows, min(len(rows), int(rng.integers(3, 13))), replace=False))
        with torch.random.fork_rng(devices=[]):  # the lesson's own generator is left as it was
            with forbidden(("copycat_lite.experiments.analyses", "toy_model"), step="measuring an untrained model",
                           namespace=namespace):
                out = my_untrained_attribution(world, seed, frames, some.copy())
        expect(isinstance(out, (tuple, list)) and len(out) == 2, "return the pair (model, its attribution dict)")
        model, found = out
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            fresh = world.build_method("BCOH")
        expect(type(model) is type(fresh), "the model must be a BCOH, built by the world")
        mine, ref = model.state_dict(), fresh.state_dict()
        expect(mine.keys() == ref.keys() and all(mine[k].shape == ref[k].shape for k in ref),
               "the model must have the world's BCOH architecture: build it with the world")
        expect(all(torch.equal(mine[k], ref[k]) for k in ref),
               "the model's weights are not those of a BCOH built right after torch.manual_seed(seed), with the seed "
               "given to the function: seed first, then build, and do not train it")
        fresh.eval()
        expected = lead.lead_attribution(fresh, frames, some, score="brake")
        expect(isinstance(found, dict) and set(found) == set(expected),
               "return the dict of the lead-car measure of section 4, for this model")
        expect(found["frames"] == len(some), "measure the rows you are given, all of them")
        throttle = lead.lead_attribution(fresh, frames, some, score=0)
        for key, value in expected.items():
            if not _same_entry(found[key], value):
                expect(not all(_same_entry(found[k], v) for k, v in throttle.items()),
                       "that is the throttle score's attribution: measure the braking score, as section 4 does")
                fail(f"the measure's {key!r} differs from this model's on these rows, with the braking score")
    passed(f"{n} random seeds and sets of rows: an untrained BCOH of each seed, and its lead-car attribution")


# ---------------------------------------------------------------------------------------------
# Exercise 06·3: attribution in a box

@_hidden
def _box_share(maps: np.ndarray, top: int, left: int, height: int, width: int, shrink: int = 0,
               positive_only: bool = True) -> np.ndarray:
    maps = np.asarray(maps, np.float64)
    box = np.zeros(maps.shape[1:], bool)
    box[top:top + height - shrink, left:left + width - shrink] = True
    if positive_only:
        return _shares(maps, box)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (maps * box).sum(axis=(1, 2)) / maps.sum(axis=(1, 2))


def check_box_share(my_box_share: Callable, namespace: dict | None = None, n: int = 8) -> None:
    """Exercise 06·3: per map, the share of its positive mass inside rows ``top .. top+height-1`` and columns
    ``left .. left+width-1``; nan for a map without positive mass."""
    rng = new_rng()
    for batch, height, width in zip(sizes(rng, 2, 6, n), sizes(rng, 4, 20, n), sizes(rng, 4, 20, n)):
        maps = rng.uniform(-1, 1, (batch, height, width)) * rng.uniform(0.1, 10.0)
        empty = int(rng.integers(1, batch))
        maps[empty] = -np.abs(maps[empty])  # a map without positive mass
        maps = maps.astype(rng.choice([np.float32, np.float64]))
        h, w = int(rng.integers(2, height + 1)), int(rng.integers(2, width + 1))
        top, left = int(rng.integers(0, height - h + 1)), int(rng.integers(0, width - w + 1))
        given = maps.copy()
        with forbidden((_ATTENTION, "mass_inside"), step="the share inside a box", namespace=namespace):
            out = my_box_share(given, top, left, h, w)
        expect(np.array_equal(given, maps), "the maps were changed in place: leave them as they are (clip a copy)")
        try:
            out = np.asarray(out, np.float64)
        except (TypeError, ValueError):
            fail(f"return an array of shares, one per map, not {type(out).__name__}")
        expect(out.shape == (batch,), f"one share per map: shape (B,) = {(batch,)} here, yours has shape {out.shape}")
        expected = _box_share(maps, top, left, h, w)
        empty = np.isnan(expected)
        expect(np.array_equal(np.isnan(out), empty) or not empty.any(),
               "a map without any positive mass has no share: return nan for it (and only for it)")
        if np.allclose(out[~empty], expected[~empty], rtol=1e-5, atol=1e-9) and np.array_equal(np.isnan(out), empty):
            continue
        slips = {"off by one: the box is rows top .. top+height-1 and columns left .. left+width-1, height rows and "
                 "width columns": _box_share(maps, top, left, h, w, shrink=1),
                 "the negative attribution is kept: clip the maps at 0 before summing":
                     _box_share(maps, top, left, h, w, positive_only=False),
                 "the box is transposed: rows top .. top+height-1, columns left .. left+width-1":
                     _box_share(maps, left, top, w, h) if max(left + w, top + h) <= min(height, width) else None}
        for message, wrong in slips.items():
            if wrong is not None:
                fine = np.isfinite(wrong) & np.isfinite(out)
                expect(not (fine.any() and np.allclose(out[fine], wrong[fine], rtol=1e-5, atol=1e-9)), message)
        fail("each share must be the map's positive mass inside the box over its whole positive mass")
    passed(f"{n} random sets of maps (4 to 20 pixels a side, one without positive mass in each) and boxes")
