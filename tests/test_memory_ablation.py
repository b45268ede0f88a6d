import numpy as np
import pytest
import torch

from copycat_lite.analysis.memory import ablated_policy, has_memory, memory_transform
from copycat_lite.methods import make_method


def small(name):
    torch.manual_seed(0)
    return make_method(name, history_frames=3, action_dim=1, image_size=16, feature_dim=8, head_hidden=8)


def test_ablations_replace_the_memory_the_policy_head_reads():
    model = small("OURS")
    history = torch.rand(6, 3, 3, 16, 16)
    intact = model.act(history)
    zeros = ablated_policy(model, memory_transform("zeros"))(history)
    assert zeros.shape == intact.shape and not np.allclose(zeros, intact)
    # a bank holding only the memories of these very states, in order: drawing from it changes the pairing
    bank = model.memory_feature(history).detach()
    same = ablated_policy(model, lambda m: m)(history)
    assert np.allclose(same, intact, atol=1e-6)
    shuffled = ablated_policy(model, memory_transform("shuffled", bank, seed=1))(history)
    assert not np.allclose(shuffled, intact)
    # the action's bounds still hold
    assert np.all(np.abs(zeros) <= 1.0)


def test_only_ours_has_a_memory_and_bad_ablations_are_refused():
    assert has_memory(small("OURS")) and not has_memory(small("BCOH"))
    with pytest.raises(ValueError, match="ablations are"):
        memory_transform("noise")
    with pytest.raises(ValueError, match="bank"):
        memory_transform("shuffled")
