"""The four baselines (HD, FCA, Keyframe, DAgger) at tiny sizes: what each one promises, checked."""

import dataclasses

import numpy as np
import pytest
import torch

from copycat_lite.data import HistoryBatches, frames_to_history
from copycat_lite.data.collect import collect_demonstrations
from copycat_lite.experiments.runner import run_one
from copycat_lite.experiments.worlds import ToyWorld
from copycat_lite.methods import make_method, train_dagger
from copycat_lite.methods.base import mse
from copycat_lite.methods.dagger import QueryBudget
from copycat_lite.methods.fca import FightingCopycatAgents
from copycat_lite.methods.hd import HistoricalDropout
from copycat_lite.methods.keyframe import KeyframeFocused, keyframe_weights, previous_actions
from copycat_lite.presets import get_preset
from copycat_lite.worlds.toy import ToyExpert

torch.set_num_threads(1)

SIZES = dict(history_frames=3, action_dim=2, image_size=16, feature_dim=8)
BASELINES = ("HD", "FCA", "Keyframe", "DAgger")






def snapshot(parameters):
    return [p.detach().clone() for p in parameters]


def same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b))


# -- every baseline ----------------------------------------------------------

@pytest.mark.parametrize("name", BASELINES)
def test_loss_action_and_one_training_step(synthetic_demos, name):
    method = make_method(name, **SIZES)
    demos = synthetic_demos()
    method.prepare(demos)
    b = HistoryBatches(demos, 3).sample(6, torch.Generator().manual_seed(0))
    assert method(b.history).shape == (6, 2)
    action = method.act(b.history)
    assert action.shape == (6, 2) and np.all(np.abs(action) <= 1)
    assert method.features(b.history).shape == (6, 8)
    method.train()
    loss, logs = method.loss(b)
    assert loss.ndim == 0 and torch.isfinite(loss) and np.isfinite(logs["action_mse"])
    optimizer = method.configure_optimizer(1e-3)
    torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer)  # what the trainer builds on it
    logs = method.train_step(b, optimizer)
    assert all(np.isfinite(v) for v in logs.values())


# -- HD ----------------------------------------------------------------------

def test_hd_drops_the_past_of_about_half_the_samples_and_nothing_else():
    hd = HistoricalDropout(**SIZES)
    history = torch.rand(2000, 3, 3, 16, 16, generator=torch.Generator().manual_seed(1))
    original = history.clone()
    out, dropped = hd.drop_history(history, torch.Generator().manual_seed(2))
    assert torch.equal(history, original)  # the batch is not changed in place
    assert 0.45 < dropped.float().mean().item() < 0.55
    assert torch.equal(out[:, 0], history[:, 0])  # the current frame is always kept
    assert torch.equal(out[~dropped], history[~dropped])  # kept samples are untouched
    for k in (1, 2):
        assert torch.equal(out[dropped, k], history[dropped, 0])  # dropped: copies of o_t
    blank, dropped = HistoricalDropout(**SIZES, fill="blank").drop_history(history, torch.Generator().manual_seed(2))
    assert torch.count_nonzero(blank[dropped, 1:]) == 0 and torch.equal(blank[:, 0], history[:, 0])


def test_hd_drops_only_in_training_mode(make_batch):
    b = make_batch()
    always = HistoricalDropout(**SIZES, drop_probability=1.0)
    always.train()
    loss, logs = always.loss(b)
    still = b.history[:, :1].expand_as(b.history)
    assert logs["dropped_fraction"] == 1.0 and torch.allclose(loss, mse(always(still), b.action))
    always.eval()
    loss, logs = always.loss(b)
    assert logs["dropped_fraction"] == 0.0 and torch.allclose(loss, mse(always(b.history), b.action))


# -- FCA ---------------------------------------------------------------------

def test_fca_one_optimizer_over_every_parameter_once():
    fca = FightingCopycatAgents(**SIZES)
    optimizer = fca.configure_optimizer(1e-3)
    assert isinstance(optimizer, torch.optim.Optimizer)
    in_groups = [id(p) for group in optimizer.param_groups for p in group["params"]]
    assert sorted(in_groups) == sorted(id(p) for p in fca.parameters())


def test_fca_half_steps_move_the_right_parameters(make_batch):
    """Step 1 moves only the adversary D; step 2 only the encoder E and the head F."""
    fca = FightingCopycatAgents(**SIZES)
    optimizer = fca.configure_optimizer(1e-2)
    snapshots = [(snapshot(fca.adversary.parameters()), snapshot(fca.policy_parameters()))]
    original_step = optimizer.step

    def step_and_snapshot(*args, **kwargs):
        out = original_step(*args, **kwargs)
        snapshots.append((snapshot(fca.adversary.parameters()), snapshot(fca.policy_parameters())))
        return out

    optimizer.step = step_and_snapshot
    for _ in range(2):  # the second call also checks that Adam's moments do not move a skipped part
        start = len(snapshots) - 1
        fca.train_step(make_batch(), optimizer)
        (d0, g0), (d1, g1), (d2, g2) = snapshots[start:start + 3]
        assert not same(d0, d1) and same(g0, g1)  # (1) D only
        assert same(d1, d2) and not same(g1, g2)  # (2) E and F only
    assert len(snapshots) == 5


def test_fca_gains_nothing_from_an_adversary_already_worse_than_guessing(make_batch):
    """Past the uninformed adversary's error the encoder's gradient is the imitation gradient alone."""
    fca = FightingCopycatAgents(**SIZES)
    with torch.no_grad():
        fca.adversary[-1].bias.fill_(100.0)  # D's error is far above that of predicting the mean a_{t-1}
    b = make_batch()
    optimizer = fca.configure_optimizer(0.0)  # lr 0: the step leaves the weights, and the gradients, in place
    fca.train_step(b, optimizer)
    with_adversary = [p.grad.clone() for p in fca.policy_parameters()]
    fca.zero_grad(set_to_none=True)
    mse(fca(b.history), b.action).backward()
    assert all(torch.allclose(g, p.grad) for g, p in zip(with_adversary, fca.policy_parameters()))
    uninformed = FightingCopycatAgents.uninformed_mse(b.prev_action)
    assert torch.isclose(uninformed, ((b.prev_action - b.prev_action.mean(0)) ** 2).mean())


def test_fca_validation_loss_is_the_action_mse(make_batch):
    fca = FightingCopycatAgents(**SIZES)
    b = make_batch()
    loss, logs = fca.loss(b)
    assert torch.allclose(loss, mse(fca(b.history), b.action))
    assert np.isfinite(logs["adversary_mse"]) and logs["action_mse"] == pytest.approx(loss.item())


# -- Keyframe ----------------------------------------------------------------

def test_keyframe_weights_top_ten_percent_and_ties():
    ape = np.arange(50, dtype=float)
    weights, tau = keyframe_weights(ape)
    assert sorted(np.flatnonzero(weights == 5)) == [45, 46, 47, 48, 49] and tau == 44
    assert set(np.unique(weights)) == {1.0, 5.0}
    tied = np.array([10.0, 9.0, 9.0, 9.0] + [1.0] * 16)  # top 2 of 20 would split the 9s: none of them goes up
    weights, tau = keyframe_weights(tied)
    assert tau == 9.0 and list(np.flatnonzero(weights == 5)) == [0]
    assert np.all(keyframe_weights(np.ones(30))[0] == 1)  # all equal: nothing stands out


def test_keyframe_previous_actions_are_zero_padded_before_an_episode_start(synthetic_demos):
    demos = synthetic_demos(episode_lengths=(4, 3), action_dim=1)
    window = previous_actions(demos, 3)
    a = demos.actions[:, 0]
    assert np.allclose(window[0], 0)
    assert np.allclose(window[2], [a[1], a[0], 0])
    assert np.allclose(window[3], [a[2], a[1], a[0]])
    assert np.allclose(window[4], 0)  # the second episode starts: nothing from the first leaks in
    assert np.allclose(window[6], [a[5], a[4], 0])


def test_keyframe_prepare_and_weighted_mean(make_batch, synthetic_demos):
    demos = synthetic_demos(episode_lengths=(40, 40), action_dim=2)
    keyframe = KeyframeFocused(**SIZES, ape_epochs=2)
    with pytest.raises(RuntimeError, match="prepare"):
        keyframe.train().loss(make_batch())
    ranked = np.arange(10, 80)
    keyframe.prepare(demos, ranked)
    weights = keyframe.row_weights.numpy()
    assert weights.shape == (80,) and np.all(weights[:10] == 1)  # rows not ranked keep weight 1
    assert 0 < np.sum(weights[ranked] == 5) <= 7 and set(np.unique(weights)) <= {1.0, 5.0}
    assert "row_weights" not in keyframe.state_dict()
    b = make_batch(rows=torch.tensor([0, 1, 2, 3, 4, 5]))
    keyframe.row_weights = torch.tensor([5.0, 1, 1, 1, 1, 1])
    per_sample = torch.mean((keyframe(b.history) - b.action) ** 2, dim=1)
    loss, logs = keyframe.train().loss(b)
    assert torch.allclose(loss, (5 * per_sample[0] + per_sample[1:].sum()) / 10)
    assert logs["key_fraction"] == pytest.approx(1 / 6)
    loss, _ = keyframe.eval().loss(b)  # validation: the plain action MSE
    assert torch.allclose(loss, per_sample.mean())


# -- DAgger on the toy world -------------------------------------------------

TAKEOVER = 5


def tiny_toy_settings():
    return dataclasses.replace(
        get_preset("smoke").toy, image_size=16, feature_dim=8, takeover_step=TAKEOVER, train_episodes=2,
        val_episodes=1, iterations=6, batch_size=8, eval_every=3, eval_episodes=1, seeds=(0,),
    )


def tiny_toy_world() -> ToyWorld:
    return ToyWorld(name="toy", preset="smoke", settings=tiny_toy_settings())


@pytest.fixture(scope="module")
def toy_data():
    demos = collect_demonstrations(tiny_toy_world().make_env, ToyExpert, n_episodes=3, seed=0,
                                   state_keys=("speed",), progress=False)
    return demos.split_episodes(1)


def test_dagger_queries_only_learner_states_within_budget(toy_data):
    settings = tiny_toy_settings()
    train_demos, _ = toy_data
    method = tiny_toy_world().build_method("DAgger")
    queried, fitted = [], []

    def expert(env, info):
        queried.append({"t": info["t"], "speed": info["speed"], "label": info["expert_action"].copy()})
        return info["expert_action"]

    def fit(m, demos):  # no training: the policy stays fixed, so its every action can be checked below
        fitted.append(len(demos))

    result = train_dagger(method, train_demos, fit, tiny_toy_world().make_env, expert_action=expert,
                          takeover_step=TAKEOVER, env_seed=50_000, rounds=3, query_budget=40, progress=False)
    assert result.expert_queries == len(queried) == 40
    assert [r["queries"] for r in result.rounds] == [14, 13, 13]
    assert all(q["t"] >= TAKEOVER for q in queried)  # never in the expert-driven prefix
    assert fitted[0] == len(train_demos) and len(fitted) == 4 and fitted == sorted(fitted)

    data = result.data
    added = data.subset(slice(len(train_demos), len(data)))
    learner_rows = np.flatnonzero(added.timesteps >= TAKEOVER)
    assert len(learner_rows) == 40
    assert np.allclose(added.actions[learner_rows, 0], [q["label"][0] for q in queried])
    assert np.allclose(added.state["speed"][learner_rows], [q["speed"] for q in queried])
    # the learner drove: its action on each history (built like the demonstrations') is what was executed
    batches = HistoryBatches(added, settings.history_frames, first_timestep=TAKEOVER)
    history = batches.batch(torch.from_numpy(learner_rows)).history
    assert np.allclose(method.act(history), added.state["executed_action"][learner_rows], atol=1e-6)
    assert np.allclose(data.state["executed_action"][: len(train_demos)], train_demos.actions)


def test_dagger_budget_is_hard():
    budget = QueryBudget(lambda env, info: np.zeros(1), 2)
    budget(None, {}), budget(None, {})
    with pytest.raises(RuntimeError, match="budget"):
        budget(None, {})
    assert budget.used == 2


def test_frames_to_history_layout():
    frames = [np.full((4, 4, 3), k, np.uint8) for k in range(3)]
    history = frames_to_history(frames)
    assert history.shape == (1, 3, 3, 4, 4) and history[0, 2].max() == pytest.approx(2 / 255)


# -- the toy pipeline, end to end --------------------------------------------

@pytest.mark.parametrize("name", BASELINES)
def test_toy_pipeline_runs_each_baseline(name, toy_data):
    run = run_one(tiny_toy_world(), name, 0, toy_data, progress=False)
    assert run.method == name and len(run.evaluation.rollouts) == 1
    assert np.isfinite(run.metrics["val_action_mse"]) and np.isfinite(run.metrics["best_val_loss"])
    if name == "DAgger":
        assert run.metrics["expert_queries"] == run.model.query_budget
        assert run.metrics["dagger_rounds"] == run.model.rounds
