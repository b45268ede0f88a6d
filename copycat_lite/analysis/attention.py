"""Attention maps: Grad-CAM (captum) on the last convolutional layer, and how much of it lands on the lead car.

The paper's appendix ("Reactions to traffic lights") shows Grad-CAM maps in which
OURS looks at the traffic light while BCOH and Keyframe look at "spurious road
features". The toy world has a cue of the same kind: the lead car, 12 to 16 pixels
of a 32 px frame, is what the expert brakes for (until it turns off; then the
lights do). Taught in ``notebooks/06_attention_maps.ipynb``.

Grad-CAM (Selvaraju et al.) weights each feature map ``A_k`` of a convolutional
layer by the spatial mean of the gradient of a score ``y`` with respect to it,
``alpha_k = mean_ij dy/dA_k[i, j]``, and keeps ``ReLU(sum_k alpha_k A_k)``: where the
layer sees things that raise the score. captum's ``LayerGradCam`` computes it and
``LayerAttribution.interpolate`` upsamples the coarse map to the frame.

Choices (the paper names only "Grad-CAM"):

* **The layer**: the encoder's last convolution, read *after its ReLU* (the
  rectified feature maps Grad-CAM was defined on). A method's layers are named by
  :func:`gradcam_layers`.
* **OURS has two encoders.** Its action head reads the policy stream's feature of
  ``o_t`` and the memory feature ``m_t`` *through a stop-gradient*, so autograd sees
  no path from the action back into the memory encoder: Grad-CAM there is
  undefined (captum stops with "appears to not have been used in the graph"),
  although the action does depend on ``m_t``. So OURS gets two
  maps: ``"policy"`` (its policy encoder, the stream that reads ``o_t``: the one
  compared with BCOH's encoder) and ``"memory"``, computed through
  :func:`attribution_forward`, which evaluates the same action with the
  stop-gradient left out. The stop-gradient changes gradients in training, never
  values, so this map attributes the very action the policy takes.
* **The score**: ``"norm"`` (``||a_t||``), an action dimension ``d`` (``a_t[d]``), or
  ``"brake"`` (``-a_t[0]``, the toy world's braking command: positive attribution
  marks what pushes the policy to brake: the lead car, a red light).
* **How much lands on a small object.** A map is only as fine as its layer (8x8 cells
  for the toy world's 32 px frames: 4 px a cell), and the lead car covers three or
  four rows by four columns (12 to 16 pixels), not aligned with the cells, so even a
  map that puts all its mass on the lead car's cells puts much of it *beside* the
  car. :func:`mass_inside` gives the share inside a mask with its chance level (the
  mask's share of the frame); on the mask grown by one cell (:func:`dilate`) the
  share and its chance are both larger and compare at the map's own resolution;
  :func:`pointing_hits` asks whether the map's peak falls there.
* Maps are computed in eval mode on the frame the policy reads now (``o_t``); a
  history method's last layer sees every history frame stacked on channels, at the
  same pixel positions, so its map is drawn over ``o_t`` too.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from captum.attr import LayerAttribution, LayerGradCam
from scipy import ndimage
from torch import nn

from ..methods.base import Method

Score = str | int


def rectified_last_conv(encoder: nn.Module) -> nn.Module:
    """The layer Grad-CAM reads in an encoder: its last convolution's rectified output (``gradcam_layer``)."""
    return encoder.gradcam_layer


def gradcam_layers(method: Method) -> dict[str, nn.Module]:
    """The layers Grad-CAM reads for a method, by name: ``{"encoder": ...}``, or OURS's ``"policy"`` and ``"memory"``."""
    if hasattr(method, "policy_encoder") and hasattr(method, "memory_encoder"):
        return {"policy": rectified_last_conv(method.policy_encoder),
                "memory": rectified_last_conv(method.memory_encoder)}
    if hasattr(method, "memory_encoder"):  # the memory-only ablation
        return {"memory": rectified_last_conv(method.memory_encoder)}
    if hasattr(method, "encoder"):
        return {"encoder": rectified_last_conv(method.encoder)}
    raise ValueError(f"{type(method).__name__} has no encoder Grad-CAM knows about")


def attribution_forward(method: Method) -> Callable[[torch.Tensor], torch.Tensor]:
    """``history -> a_t``, the method's action, with every path to the action open to gradients.

    For OURS the memory feature enters the action head without the training-time
    stop-gradient (same values, see the module's docstring), and so does the memory-only
    ablation's (its residual controller's action is ``a_{t-1} + r_t``: the images decide
    ``r_t``); every other method is its own forward.
    """
    if hasattr(method, "policy_encoder") and hasattr(method, "memory_feature"):
        def forward(history: torch.Tensor) -> torch.Tensor:
            fused = torch.cat([method.policy_encoder(history[:, 0]), method.memory_feature(history)], dim=1)
            return method.policy_head(fused)

        return forward
    if hasattr(method, "controller_head"):  # the memory-only ablation (its heads read m_t, its controller sg(m_t))
        if method.reads_previous_action:  # the residual controller, a_{t-1} + r_t: a_{t-1} is no image's,
            return lambda history: method.residual_head(method.features(history))  # so the gradient is r_t's
        return lambda history: method.controller_head(method.features(history))  # sg(m_t)'s values, with gradients
    return method


def score_function(forward: Callable[[torch.Tensor], torch.Tensor], score: Score) -> Callable[[torch.Tensor], torch.Tensor]:
    """``history -> (B,)``: the scalar per sample whose Grad-CAM is taken."""
    if score == "norm":
        return lambda history: torch.linalg.vector_norm(forward(history), dim=1)
    if score == "brake":
        return lambda history: -forward(history)[:, 0]
    if isinstance(score, (int, np.integer)) and not isinstance(score, bool):
        return lambda history: forward(history)[:, int(score)]
    raise ValueError(f"score must be 'norm', 'brake' or an action dimension (int), got {score!r}")


def grad_cam(forward: Callable[[torch.Tensor], torch.Tensor], layer: nn.Module, inputs: torch.Tensor,
             score: Score = "norm", size: tuple[int, int] | None = None, relu: bool = True,
             batch_size: int = 256) -> np.ndarray:
    """Grad-CAM maps ``(B, H, W)`` of ``score`` at ``layer``, upsampled (bilinear) to ``size``.

    ``inputs`` is what ``forward`` takes (a ``(B, K, C, H, W)`` history for a method);
    ``size`` defaults to its last two dimensions (the frame). ``relu=True`` is Grad-CAM
    as published (only evidence *for* the score); ``relu=False`` keeps the sign.
    """
    size = tuple(inputs.shape[-2:]) if size is None else tuple(size)
    cam = LayerGradCam(score_function(forward, score), layer)
    maps = []
    for start in range(0, len(inputs), batch_size):
        chunk = inputs[start : start + batch_size]
        coarse = cam.attribute(chunk, relu_attributions=relu)  # (b, 1, h, w) at the layer's resolution
        fine = LayerAttribution.interpolate(coarse, size, interpolate_mode="bilinear")
        maps.append(fine[:, 0].detach().cpu().numpy())
    return np.concatenate(maps) if maps else np.zeros((0, *size), np.float32)


def method_grad_cam(method: Method, history: torch.Tensor, score: Score = "norm", stream: str | None = None,
                    **kwargs) -> np.ndarray:
    """Grad-CAM of a method's action on a batch of histories, at one of :func:`gradcam_layers` (default: the first)."""
    layers = gradcam_layers(method)
    stream = next(iter(layers)) if stream is None else stream
    if stream not in layers:
        raise ValueError(f"{method.name} has Grad-CAM layers {list(layers)}, not {stream!r}")
    was_training = method.training
    method.eval()
    history = history.to(next(method.parameters()).device)  # histories may come from the CPU, the model not
    try:
        return grad_cam(attribution_forward(method), layers[stream], history, score=score, **kwargs)
    finally:
        method.train(was_training)


def mass_inside(maps: np.ndarray, masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per map: (share of its positive attribution inside the mask, the mask's share of the frame).

    The second number is the chance level: what a map spread evenly over the frame
    would put inside. Maps with no positive attribution at all give ``nan``.
    """
    maps, masks = np.asarray(maps, np.float64), np.asarray(masks, bool)
    if maps.shape != masks.shape:
        raise ValueError(f"maps {maps.shape} and masks {masks.shape} must have the same shape")
    positive = np.clip(maps, 0.0, None)
    total = positive.sum(axis=(1, 2))
    inside = (positive * masks).sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(total > 0, inside / np.where(total > 0, total, 1.0), np.nan)
    return share, masks.mean(axis=(1, 2))


def layer_output_size(method: Method, stream: str, history: torch.Tensor) -> tuple[int, int]:
    """``(h, w)`` of the feature maps Grad-CAM reads at ``stream`` (the resolution of its maps before upsampling)."""
    layer, seen = gradcam_layers(method)[stream], {}

    def keep_shape(module, inputs, output) -> None:  # a hook that returns None leaves the output alone
        seen["shape"] = tuple(output.shape)

    handle = layer.register_forward_hook(keep_shape)
    try:
        with torch.no_grad():
            attribution_forward(method)(history[:1].to(next(method.parameters()).device))
    finally:
        handle.remove()
    return tuple(seen["shape"][-2:])


def dilate(masks: np.ndarray, radius: int) -> np.ndarray:
    """Each ``(H, W)`` mask grown by ``radius`` pixels in every direction (a square neighbourhood)."""
    masks = np.asarray(masks, bool)
    if radius <= 0:
        return masks.copy()
    structure = np.ones((1, 2 * radius + 1, 2 * radius + 1), bool)
    return ndimage.binary_dilation(masks.reshape(-1, *masks.shape[-2:]), structure=structure).reshape(masks.shape)


def pointing_hits(maps: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """Per map: whether its maximum lies inside the mask (the "pointing game" of Grad-CAM evaluations).

    Maps that are zero everywhere point nowhere (``False``).
    """
    maps, masks = np.asarray(maps), np.asarray(masks, bool)
    flat = maps.reshape(len(maps), -1)
    peak = flat.argmax(axis=1)
    return masks.reshape(len(masks), -1)[np.arange(len(maps)), peak] & (flat.max(axis=1) > 0)


def normalise_maps(maps: np.ndarray) -> np.ndarray:
    """Each map scaled to [0, 1] by its own maximum (for display; an all-zero map stays zero)."""
    maps = np.clip(np.asarray(maps, np.float64), 0.0, None)
    peak = maps.reshape(len(maps), -1).max(axis=1)
    return maps / np.where(peak > 0, peak, 1.0)[:, None, None]


__all__ = ["attribution_forward", "dilate", "grad_cam", "gradcam_layers", "layer_output_size", "mass_inside",
           "method_grad_cam", "normalise_maps", "pointing_hits", "rectified_last_conv", "score_function"]
