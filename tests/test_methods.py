import numpy as np
import pytest
import torch

from copycat_lite.analysis.intervention import intervene_history
from copycat_lite.methods import BCOH, BCSO, ResidualActionPrediction, make_method, residual_target

SIZES = dict(history_frames=3, action_dim=2, image_size=32, feature_dim=16)




@pytest.mark.parametrize("name", ["BCSO", "BCOH", "OURS"])
def test_shapes_and_finite_loss(make_batch, name):
    method = make_method(name, **SIZES)
    b = make_batch(b=4, image_size=32)
    assert method(b.history).shape == (4, 2)
    assert method.act(b.history).shape == (4, 2)
    assert method.features(b.history).shape == (4, 16)
    loss, logs = method.loss(b)
    assert torch.isfinite(loss) and "action_mse" in logs


def test_wrong_history_shape_is_one_clear_error():
    with pytest.raises(ValueError, match=r"expects histories of shape \(B, 3, C, H, W\)"):
        make_method("BCOH", **SIZES)(torch.rand(4, 2, 3, 32, 32))
    with pytest.raises(ValueError, match="expected frames of shape"):
        make_method("BCOH", **SIZES)(torch.rand(4, 3, 3, 24, 24))
    with pytest.raises(ValueError, match="Unknown method"):
        make_method("GAIL", **SIZES)


def test_bcso_reads_only_the_current_frame_and_bcoh_reads_the_past(make_batch):
    b = make_batch(b=4, image_size=32)
    changed = b.history.clone()
    changed[:, 1:] = torch.rand_like(changed[:, 1:])
    bcso, bcoh = BCSO(**SIZES), BCOH(**SIZES)
    assert torch.equal(bcso(b.history), bcso(changed))
    assert not torch.allclose(bcoh(b.history), bcoh(changed))


def test_residual_target():
    a, prev = torch.tensor([[0.5, -1.0]]), torch.tensor([[0.2, -1.0]])
    assert torch.allclose(residual_target(a, prev), torch.tensor([[0.3, 0.0]]))


def test_ours_policy_loss_sends_no_gradient_into_the_memory_stream(make_batch):
    """The stop-gradient: L2(a_t) alone must leave the memory encoder's gradients at zero."""
    ours = ResidualActionPrediction(**SIZES)
    b = make_batch(b=4, image_size=32)
    action, residual = ours.streams(b.history)
    ((action - b.action) ** 2).mean().backward()
    memory_grads = [p.grad for p in ours.memory_encoder.parameters()]
    assert all(g is None or torch.count_nonzero(g) == 0 for g in memory_grads)
    assert any(p.grad is not None and torch.count_nonzero(p.grad) > 0 for p in ours.policy_encoder.parameters())


def test_ours_memory_stream_learns_from_the_residual_loss(make_batch):
    ours = ResidualActionPrediction(**SIZES)
    b = make_batch(b=4, image_size=32)
    _, residual = ours.streams(b.history)
    ((residual - residual_target(b.action, b.prev_action)) ** 2).mean().backward()
    assert any(torch.count_nonzero(p.grad) > 0 for p in ours.memory_encoder.parameters())
    assert all(p.grad is None for p in ours.policy_encoder.parameters())


def test_ours_policy_stream_receives_exactly_the_current_frame(make_batch):
    """What the policy encoder is handed, recorded by a hook: o_t itself, whatever the past frames hold."""
    ours = ResidualActionPrediction(**SIZES)
    b = make_batch(b=4, image_size=32)
    received = []
    ours.policy_encoder.register_forward_hook(lambda module, inputs, output: received.append(inputs[0].clone()))
    changed = b.history.clone()
    changed[:, 1:] = torch.rand_like(changed[:, 1:])
    ours(b.history)
    ours(changed)
    assert len(received) == 2
    assert torch.equal(received[0], b.history[:, 0])  # o_t, not o_{t-1} or a stack of frames
    assert torch.equal(received[1], received[0])  # the past frames never reach it directly


def test_intervention_replaces_every_history_frame_and_nothing_else(make_batch):
    b = make_batch(b=4, image_size=32)
    done = intervene_history(b.history)
    assert done.shape == b.history.shape
    for k in range(3):
        assert torch.equal(done[:, k], b.history[:, 0])
    assert not torch.equal(done, b.history)
    done[:, 1] += 1  # a copy, not a view onto the current frame
    assert torch.equal(done[:, 0], b.history[:, 0])


def test_act_clips_to_the_worlds_action_bounds_not_to_one(make_batch):
    bcso = BCSO(**SIZES)
    with torch.no_grad():
        bcso.head.bias.fill_(5.0)  # every raw output far above any bound
    b = make_batch(b=4, image_size=32)
    assert np.allclose(bcso.act(b.history), 1.0)  # the default: [-1, 1]
    bcso.set_action_bounds([-0.4, -0.4], [0.4, 0.2])
    assert np.allclose(bcso.act(b.history), [0.4, 0.2])
    assert bcso(b.history).min() > 1.0  # forward itself is not clipped: the loss sees raw outputs
    with pytest.raises(ValueError, match="low <= high"):
        bcso.set_action_bounds(1.0, -1.0)


def test_a_world_builds_its_methods_with_its_own_bounds():
    from copycat_lite.experiments.worlds import make_world

    humanoid = make_world("Humanoid-v5", "smoke").build_method("BCSO")
    assert humanoid.action_dim == 17 and torch.allclose(humanoid.action_high, torch.full((17,), 0.4))
    toy = make_world("toy", "smoke").build_method("OURS")
    assert toy.action_dim == 1 and toy.action_low.item() == -1.0
