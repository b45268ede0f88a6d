"""FCA: Fighting Copycat Agents (Wen et al. 2020), adversarial removal of ``a_{t-1}``.

Three parts:

* the **encoder** ``E`` reads the whole history ``o~_t`` and gives an embedding ``e_t``;
* the **action head** ``F(e_t)`` predicts ``a_t``;
* the **adversary** ``D([e_t, a_t])`` tries to recover ``a_{t-1}`` from the embedding.
  It is given ``a_t`` (the demonstrated one) so that it measures what ``e_t`` says
  about the *previous* action beyond what the current action already tells.

Training alternates two half-steps on every batch, as the authors' code does (no
gradient-reversal layer):

1. ``loss_D = MSE(D([sg(e_t), a_t]), a_{t-1})``, a step on ``D`` only;
2. ``loss_G = MSE(F(e_t), a_t) - lambda * min(MSE(D([e_t, a_t]), a_{t-1}), c)``, a step on
   ``E`` and ``F`` only: imitate ``a_t``, and make the (just updated) adversary fail.

Choices the paper leaves open, and ours:

* ``E`` is the same :class:`~copycat_lite.methods.networks.ConvEncoder` on the stacked
  history as BCOH's, and ``F`` the same linear head, so FCA is exactly BCOH plus an
  adversary. (The authors, on state-based Hopper, use three Linear-BatchNorm-LeakyReLU
  blocks and a 100-d embedding, and an MLP for ``F``.)
* ``D`` is an MLP with one hidden layer of ``adversary_hidden = 300`` units and
  LeakyReLU(0.2) (their width; the activation is that of their encoder).
* ``lambda = adversary_weight = 1`` (their default).
* One Adam over two parameter groups (adversary; encoder and head), the trainer's
  learning rate and betas (0.9, 0.999) for both, as the paper applies the same
  optimiser settings to every method; the authors used betas (0.5, 0.999) and lr
  2e-4. Each half-step clears the other part's gradients to ``None`` before
  ``optimizer.step()``: Adam skips a parameter without a gradient, so neither its
  weights nor its moment estimates move.
* **The adversarial reward is capped** at ``c``, the error of an *uninformed* adversary
  (one that predicts the batch's mean ``a_{t-1}``; detached). Without a cap the encoder's
  objective is unbounded below: scaling the embedding up makes ``D``'s error as large as
  it likes, and that term then swamps the imitation term. Measured without the cap (lite
  MuJoCo-Image, Hopper, seed 0): the validation action MSE was 3e7 at every validation
  and the policy fell after 16 steps. An adversary doing worse than guessing the mean is
  already fooled; past that point the encoder gains nothing (its gradient is zero), so
  the cap removes only the degenerate solution. (The authors' encoder has BatchNorm in
  its hidden layers but an unbounded last layer; their code has no cap.)
* MSE is the mean over batch *and* action dimensions, like every method here (the
  authors sum over action dimensions); both terms scale alike, so ``lambda`` keeps
  its meaning.
* ``loss(batch)``, which validation and early stopping read, is the action MSE alone;
  the adversary's MSE is logged beside it. The adversarial term has no floor (the
  encoder can always make ``D`` worse), so it would make a poor stopping signal.

* The velocity regularisation (``velocity_weight = w``, off by default; see
  :mod:`copycat_lite.methods.base`): a linear head on ``e_t`` predicts ``v_t``; it belongs to
  the encoder's part (its parameter group), and the encoder's half-step minimises
  ``(1 - w) * loss_G + w * velocity MSE``; the adversary's half-step is unchanged.
  ``memory_final_relu`` is accepted and ignored (FCA has no memory stream).

In the paper (Section 5) FCA falls below BCOH on CARLA and MuJoCo-Image: the
adversarial game is hard to balance with high-dimensional image input.
"""

from __future__ import annotations

import torch
from torch import nn

from .base import Method, mse
from .networks import make_encoder, make_head, stack_frames


class FightingCopycatAgents(Method):
    name = "FCA"
    feature_name = "embedding e_t"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 adversary_weight: float = 1.0, adversary_hidden: int = 300, channels: int = 3,
                 backbone: str = "cnn", head_hidden: int = 0, velocity_weight: float = 0.0,
                 velocity_keys: tuple[str, ...] = (), velocity_dim: int | None = None, memory_final_relu: bool = True):
        super().__init__(history_frames, action_dim)
        self.adversary_weight = adversary_weight
        self.encoder = make_encoder(backbone, channels * history_frames, image_size, feature_dim)
        self.head = make_head(feature_dim, action_dim, head_hidden)
        self.adversary = nn.Sequential(
            nn.Linear(feature_dim + action_dim, adversary_hidden), nn.LeakyReLU(0.2),
            nn.Linear(adversary_hidden, action_dim),
        )
        self.init_velocity(velocity_weight, velocity_keys, velocity_dim, {"encoder": feature_dim})  # last

    def features(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        return self.encoder(stack_frames(history))

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(history))

    def policy_parameters(self) -> list[nn.Parameter]:
        """The parameters of ``E`` and ``F`` (the "generator" of the adversarial game), and the velocity head's."""
        velocity = [*self.velocity_heads.parameters()] if self.regularises_velocity else []
        return [*self.encoder.parameters(), *self.head.parameters(), *velocity]

    def adversary_mse(self, embedding: torch.Tensor, action: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor:
        return mse(self.adversary(torch.cat([embedding, action], dim=1)), prev_action)

    @staticmethod
    def uninformed_mse(prev_action: torch.Tensor) -> torch.Tensor:
        """The error of an adversary that knows nothing: it predicts the batch's mean ``a_{t-1}`` (the cap ``c``)."""
        return mse(prev_action.mean(dim=0, keepdim=True).expand_as(prev_action), prev_action).detach()

    def configure_optimizer(self, learning_rate: float, weight_decay: float = 0.0) -> torch.optim.Optimizer:
        return torch.optim.Adam([
            {"params": list(self.adversary.parameters()), "name": "adversary"},
            {"params": self.policy_parameters(), "name": "encoder and head"},
        ], lr=learning_rate, weight_decay=weight_decay)

    def loss(self, batch):
        embedding = self.features(batch.history)
        prediction = self.head(embedding)
        action_loss = self.criterion(prediction, batch.action)
        adversary_loss = self.adversary_mse(embedding, batch.action, batch.prev_action)
        return self.with_velocity(action_loss, {"action_mse": self.logged_mse(action_loss, prediction, batch.action),
                                                "adversary_mse": adversary_loss.item()}, batch, {"encoder": embedding})

    def train_step(self, batch, optimizer):
        action, prev_action = batch.action, batch.prev_action
        embedding = self.features(batch.history)

        # (1) the adversary learns to read a_{t-1} from a frozen embedding
        optimizer.zero_grad(set_to_none=True)
        adversary_loss = self.adversary_mse(embedding.detach(), action, prev_action)
        adversary_loss.backward()
        optimizer.step()  # only D has gradients: E and F are skipped

        # (2) encoder and head imitate a_t and make the updated adversary fail
        optimizer.zero_grad(set_to_none=True)
        prediction = self.head(embedding)
        action_loss = self.criterion(prediction, action)
        fooled = self.adversary_mse(embedding, action, prev_action)
        capped = torch.minimum(fooled, self.uninformed_mse(prev_action))  # no reward past an uninformed adversary
        logs = {"action_mse": self.logged_mse(action_loss, prediction, action), "adversary_mse": adversary_loss.item(),
                "adversary_mse_after": fooled.item()}
        generator_loss, logs = self.with_velocity(action_loss - self.adversary_weight * capped, logs, batch,
                                                  {"encoder": embedding})
        generator_loss.backward()
        for parameter in self.adversary.parameters():
            parameter.grad = None  # D must not move in this half-step
        optimizer.step()
        return logs
