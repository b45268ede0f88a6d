"""HD: Historical Dropout (ChauffeurNet, Bansal et al. 2018, Section 4.2).

A BCOH network whose *past* frames are taken away, during training, for half of
the samples: "for 50% of the examples, we keep only the current position". A
sample whose past is dropped can be fitted only from ``o_t``, so the network cannot
lean on the history alone, and the shortcut through ``a_{t-1}`` is made less
reliable. At evaluation (and in validation, which runs in eval mode) nothing is
dropped: the policy reads the true history, like BCOH.

Choices the paper leaves open, and ours:

* **per sample, all past frames at once**, with probability ``drop_probability``
  (0.5). The paper's own words, "a dropout layer with a probability of 0.5 on past
  observations", could also be read as element-wise ``nn.Dropout`` on the pixels;
  that leaves motion visible through the surviving pixels and rescales them by 2,
  so it would hardly remove the history. ChauffeurNet drops whole past inputs.
* **the dropped frames become copies of the current frame** (``fill="copy"``), not
  blank ones. A repeated frame is an image the network meets anyway (the
  demonstrations start every episode with ``o_{-k} = o_0``, and a stopped car
  shows it too); it carries nothing beyond ``o_t``, which is ChauffeurNet's "keep
  only the current position". A black frame is an input that never occurs at test
  time: the network can recognise "dropped" trivially and learn two policies, a
  BCSO for black histories and a BCOH for the rest, and evaluation runs only the
  second, so the regularisation would mostly vanish. ``fill="blank"`` (black
  frames, 0 before the encoder's centring) is there to try that argument out.
* The price of copies: a dropped history *is* the Section 5.4 intervention
  ``do(o~_t) = [o_t, ..., o_t]``. HD is trained on intervened histories half the
  time, so its intervention change rate is partly trained away and is not
  comparable at face value with the other methods'. Say so wherever it is reported.
* The drop mask is drawn from torch's global generator (seeded by
  :func:`~copycat_lite.seeding.seed_everything`) unless a generator is passed.
* With the velocity regularisation (``velocity_weight``, BCOH's option) the velocity head
  reads the feature of the history the network is trained on, dropped or not: a sample
  whose past is dropped is asked for ``v_t`` from ``o_t`` alone, as it is asked for ``a_t``.
"""

from __future__ import annotations

import torch

from .bc import BCOH

FILLS = ("copy", "blank")


class HistoricalDropout(BCOH):
    name = "HD"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 drop_probability: float = 0.5, fill: str = "copy", backbone: str = "cnn", head_hidden: int = 0,
                 **options):
        super().__init__(history_frames, action_dim, image_size, feature_dim, backbone=backbone,
                         head_hidden=head_hidden, **options)
        if not 0.0 <= drop_probability <= 1.0:
            raise ValueError(f"drop_probability must be in [0, 1], got {drop_probability}")
        if fill not in FILLS:
            raise ValueError(f"fill must be one of {FILLS}, got {fill!r}")
        self.drop_probability = drop_probability
        self.fill = fill

    def drop_history(self, history: torch.Tensor, generator: torch.Generator | None = None
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """(a copy of ``history`` with the past frames of some samples replaced, the boolean mask of those samples)."""
        self.check_history(history)
        dropped = torch.rand(len(history), generator=generator, device=history.device) < self.drop_probability
        out = history.clone()
        if self.fill == "copy":
            past = history[:, :1].expand(-1, self.history_frames - 1, -1, -1, -1)
        else:
            past = torch.zeros_like(history[:, 1:])
        out[dropped, 1:] = past[dropped]
        return out, dropped

    def loss(self, batch):
        history = batch.history
        dropped_fraction = 0.0
        if self.training:  # eval mode (validation, rollouts) reads the true history
            history, dropped = self.drop_history(history)
            dropped_fraction = dropped.float().mean().item()
        feature = self.features(history)
        prediction = self.head(feature)
        loss = self.criterion(prediction, batch.action)
        return self.regularised(loss, {"action_mse": self.logged_mse(loss, prediction, batch.action),
                                       "dropped_fraction": dropped_fraction}, batch, feature)
