"""The imitation loss as an option of every method (``action_loss``: "mse" or "l1"; issue 40's
recipe item: the paper's CARLA models train on L1).

At "mse" a method computes exactly what it computed before the option existed; at "l1" every
module it trains (the action, OURS's memory target, the velocity heads) is an L1, while what it
logs as ``*_mse`` stays a squared error, so that validation action MSE compares recipes.
"""

import numpy as np
import pytest
import torch

from copycat_lite.experiments.worlds import make_world, parse_overrides
from copycat_lite.methods import KNOWN_METHODS, make_method, method_class, residual_target
from copycat_lite.methods.base import l1, mse

SIZES = dict(history_frames=3, action_dim=2, image_size=16, feature_dim=8)
NETWORKS = [name for name in KNOWN_METHODS if not method_class(name).oracle]


def build(name, seed=0, action_loss=None):
    torch.manual_seed(seed)
    model = make_method(name, **SIZES)
    return model if action_loss is None else model.set_action_loss(action_loss)


def test_l1_and_mse_on_known_errors():
    prediction, target = torch.tensor([[1.0, -2.0], [0.5, 0.0]]), torch.zeros(2, 2)
    assert l1(prediction, target).item() == pytest.approx((1 + 2 + 0.5) / 4)
    assert mse(prediction, target).item() == pytest.approx((1 + 4 + 0.25) / 4)


@pytest.mark.parametrize("name", NETWORKS)
def test_mse_set_by_name_is_the_default_bit_for_bit(name, synthetic_demos, make_batch):
    demos = synthetic_demos(episode_lengths=(7, 5))
    batch = make_batch(b=6, k=3, a=2, image_size=16)
    default, named = build(name), build(name, action_loss="mse")
    for model in (default, named):
        model.prepare(demos)  # Keyframe's weights, OURS's earlier actions: the same for both
    assert default.action_loss == "mse"
    torch.manual_seed(1)  # HD drops histories at random in training: the same draws for both
    loss, logs = default.loss(batch)
    torch.manual_seed(1)
    named_loss, named_logs = named.loss(batch)
    assert loss.item() == named_loss.item() and logs == named_logs


@pytest.mark.parametrize("name", ["BCSO", "BCOH", "HD", "FCA", "Keyframe", "BCOH-two-stream"])
def test_l1_trains_the_action_on_its_absolute_error_and_logs_its_squared_error(name, synthetic_demos, make_batch):
    model = build(name, action_loss="l1")
    model.prepare(synthetic_demos(episode_lengths=(7, 5)))
    batch = make_batch(b=6, k=3, a=2, image_size=16)
    model.eval()  # no dropped history (HD), no sample weights (Keyframe): the plain action loss
    loss, logs = model.loss(batch)
    prediction = model(batch.history)
    assert loss.item() == pytest.approx(l1(prediction, batch.action).item(), rel=1e-5)
    assert logs["action_mse"] == pytest.approx(mse(prediction, batch.action).item(), rel=1e-5)
    assert loss.item() != pytest.approx(logs["action_mse"], rel=1e-3)  # the two differ on these errors


def test_ours_l1_trains_memory_and_action_on_l1(make_batch):
    model = build("OURS", action_loss="l1")
    batch = make_batch(b=6, k=3, a=2, image_size=16)
    model.eval()
    loss, logs = model.loss(batch)
    action, memory = model.streams(batch.history)
    target = residual_target(batch.action, batch.prev_action)
    assert loss.item() == pytest.approx((l1(memory, target) + l1(action, batch.action)).item(), rel=1e-5)
    assert logs["action_mse"] == pytest.approx(mse(action, batch.action).item(), rel=1e-5)
    assert logs["residual_mse"] == pytest.approx(mse(memory, target).item(), rel=1e-5)


def test_l1_gradient_is_the_sign_of_the_error(make_batch):
    """The training signal is L1's: each output's gradient is sign(error) / (B * A), whatever the error's size."""
    model = build("BCOH", action_loss="l1")
    batch = make_batch(b=6, k=3, a=2, image_size=16)
    feature = model.features(batch.history).detach().requires_grad_(False)
    prediction = model.head(feature).detach().requires_grad_(True)
    model.criterion(prediction, batch.action).backward()
    expected = torch.sign(prediction.detach() - batch.action) / prediction.numel()
    torch.testing.assert_close(prediction.grad, expected)


def test_the_velocity_term_follows_the_loss(synthetic_demos, make_batch):
    demos = synthetic_demos(episode_lengths=(7, 5))
    demos.state["v"] = demos.frames.reshape(len(demos), -1).mean(axis=1).astype(np.float32)
    torch.manual_seed(0)
    model = make_method("BCOH", **SIZES, velocity_weight=0.05, velocity_keys=("v",), velocity_dim=1)
    model.set_action_loss("l1").prepare(demos)
    batch = make_batch(b=6, k=3, a=2, image_size=16, rows=np.arange(6))
    _, logs = model.loss(batch)
    feature = model.features(batch.history)
    expected = l1(model.velocity_heads["encoder"](feature), model.velocity_targets[batch.rows])
    assert "velocity_mse" not in logs and logs["velocity_l1"] == pytest.approx(expected.item(), rel=1e-5)


def test_a_world_builds_every_method_with_the_loss_and_bad_values_are_one_clear_error():
    overrides = parse_overrides("toy", ["action_loss=l1"], "smoke")
    assert overrides == {"action_loss": "l1"}
    world = make_world("toy", "smoke", overrides)
    assert world.record_world == "toy+action_loss=l1"
    assert all(world.build_method(name).action_loss == "l1" for name in ("BCSO", "BCOH", "OURS", "DAgger"))
    assert make_world("HalfCheetah-v5", "smoke", {"action_loss": "l1"}).build_method("OURS").action_loss == "l1"
    assert make_world("toy", "smoke").build_method("OURS").action_loss == "mse"
    with pytest.raises(ValueError, match="action_loss must be one of mse, l1"):
        make_world("toy", "smoke", {"action_loss": "huber"})
    with pytest.raises(ValueError, match="action_loss must be one of mse, l1"):
        build("BCOH", action_loss="L2")
