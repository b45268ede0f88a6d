"""The paper's ablations (lesson 7): each variant's defining property, and that the runner treats it as a method."""

import numpy as np
import pytest
import torch

from copycat_lite.evaluate import rollout_policy
from copycat_lite.experiments.runner import (
    UnknownMethodError,
    check_methods,
    run_one,
    training_code_hash,
)
from copycat_lite.experiments.worlds import make_world
from copycat_lite.methods import ABLATIONS, KNOWN_METHODS, METHODS, make_method
from copycat_lite.methods.base import Method
from copycat_lite.paper import paper_table

SIZES = {"history_frames": 3, "action_dim": 2, "image_size": 32, "feature_dim": 16}


def _grads(module) -> list[torch.Tensor | None]:
    return [p.grad for p in module.parameters()]


def _reached(module) -> bool:
    return any(g is not None and torch.count_nonzero(g) > 0 for g in _grads(module))


@pytest.mark.parametrize("name", list(ABLATIONS))
def test_every_ablation_is_a_method_known_by_its_name(make_batch, name):
    model = make_method(name, **SIZES)
    b = make_batch(b=4, image_size=32)
    model.prepare(_demos_for(b))
    assert model.name == name and isinstance(model, Method)
    assert model.act(b.history, prev_action=b.prev_action).shape == (4, 2)
    assert model.features(b.history).shape[0] == 4
    loss, logs = model.loss(b)
    assert torch.isfinite(loss) and "action_mse" in logs
    assert check_methods([name]) == (name,)


def _demos_for(batch):
    """Demonstrations whose rows the batch's rows index (one episode), for ``prepare``."""
    from copycat_lite.data import Demonstrations, with_previous_actions

    n = len(batch.rows)
    actions = batch.action.numpy().astype(np.float32)
    starts = np.zeros(n, bool)
    starts[0] = True
    frames = np.zeros((n, 32, 32, 3), np.uint8)
    return Demonstrations(frames, actions, with_previous_actions(actions, starts), starts,
                          np.arange(n, dtype=np.int32), np.zeros(n, np.int32))


def test_unknown_names_list_the_ablations():
    with pytest.raises(UnknownMethodError, match="the ablations .*OURS-no-stop-gradient"):
        check_methods(["OURS-no-gradient"])
    assert KNOWN_METHODS[: len(METHODS)] == tuple(METHODS)


@pytest.mark.parametrize("name, reaches", [("OURS", False), ("OURS-target-action", False),
                                           ("OURS-target-previous-action", False), ("OURS-2-branches", False),
                                           ("OURS-no-stop-gradient", True)])
def test_the_stop_gradient_is_absent_only_where_it_should_be(make_batch, name, reaches):
    """The action loss alone: it reaches the memory stream only in the no-stop-gradient variant."""
    model = make_method(name, **SIZES)
    b = make_batch(b=4, image_size=32)
    action, _ = model.streams(b.history)
    ((action - b.action) ** 2).mean().backward()
    assert _reached(model.memory_encoder) is reaches
    assert _reached(model.policy_encoder)


def test_the_two_stream_baselines_train_both_streams_on_the_history(make_batch):
    model = make_method("BCOH-two-stream", **SIZES)
    b = make_batch(b=4, image_size=32)
    model.loss(b)[0].backward()
    assert _reached(model.memory_encoder) and _reached(model.policy_encoder)
    changed = b.history.clone()
    changed[:, 1:] = torch.rand_like(changed[:, 1:])  # the past frames only: both streams read them
    with torch.no_grad():
        for stream in (model.policy_encoder, model.memory_encoder):
            assert not torch.allclose(stream(changed.flatten(1, 2)), stream(b.history.flatten(1, 2)))
    assert not hasattr(model, "residual_head")  # no residual loss


def test_two_stream_keyframe_weights_its_loss_as_keyframe_does(synthetic_demos):
    demos = synthetic_demos(episode_lengths=(30, 30), image_size=32)
    one, two = make_method("Keyframe", **SIZES), make_method("Keyframe-two-stream", **SIZES)
    torch.manual_seed(0)
    one.prepare(demos)
    torch.manual_seed(0)
    two.prepare(demos)
    assert torch.equal(one.row_weights, two.row_weights) and (two.row_weights > 1).any()


@pytest.mark.parametrize("controller", ["residual", "learned"])
def test_a_memory_only_controller_reads_nothing_but_the_history(make_batch, controller):
    model = make_method(f"Memory-only-{controller}", **SIZES)
    b = make_batch(b=4, image_size=32)
    assert not hasattr(model, "policy_encoder")
    assert model.reads_previous_action is (controller == "residual")
    with torch.no_grad():
        out = model(b.history, prev_action=b.prev_action)
        past_changed = b.history.clone()
        past_changed[:, 1:] = torch.rand_like(past_changed[:, 1:])
        assert not torch.allclose(model(past_changed, prev_action=b.prev_action), out)  # it reads the past frames
        shifted = model(b.history, prev_action=b.prev_action + 0.25)
    if controller == "residual":  # a_t = a_{t-1} + r_t
        assert torch.allclose(shifted, out + 0.25)
        assert torch.allclose(out, b.prev_action + model.residual_head(model.features(b.history)))
        with pytest.raises(ValueError, match="pass prev_action"):
            model.act(b.history)
    else:
        assert torch.equal(shifted, out)
    # the controller head learns on sg(m_t): the memory stream follows the residual loss alone
    model.zero_grad()
    _, learned = model.heads(b.history)
    ((learned - b.action) ** 2).mean().backward()
    assert not _reached(model.memory_encoder) and _reached(model.controller_head)


def test_both_memory_only_variants_train_the_same_network():
    torch.manual_seed(0)
    residual = make_method("Memory-only-residual", **SIZES)
    torch.manual_seed(0)
    learned = make_method("Memory-only-learned", **SIZES)
    assert all(torch.equal(p, q) for p, q in zip(residual.state_dict().values(), learned.state_dict().values()))


def test_branch_i_predicts_a_t_minus_a_t_minus_i_with_zero_before_the_start(synthetic_demos):
    demos = synthetic_demos(episode_lengths=(7, 5), image_size=32)
    model = make_method("OURS-4-branches", **SIZES)
    model.prepare(demos)
    rows = torch.arange(len(demos))
    from copycat_lite.data import Batch

    batch = Batch(torch.zeros(len(demos), 3, 3, 32, 32), torch.from_numpy(demos.actions),
                  torch.from_numpy(demos.prev_actions), rows)
    targets = model.memory_targets(batch).numpy()
    assert targets.shape == (len(demos), 4, 2)
    a = demos.actions
    for row in range(len(demos)):
        t = demos.timesteps[row]
        for i in range(1, 5):
            earlier = a[row - i] if t >= i else np.zeros(2, np.float32)  # a_{t-i} = 0 before the episode
            np.testing.assert_allclose(targets[row, i - 1], a[row] - earlier, atol=1e-6)
    np.testing.assert_allclose(targets[:, 0], a - demos.prev_actions, atol=1e-6)  # branch 1 is OURS's residual
    model.eval()  # validation rows come from other demonstrations: branch 1 only, OURS's loss
    loss, logs = model.loss(batch)
    assert torch.isfinite(loss) and "residual_mse" in logs


def test_the_memory_objective_variants_predict_their_targets(make_batch):
    b = make_batch(b=4, image_size=32)
    assert torch.equal(make_method("OURS-target-action", **SIZES).memory_targets(b), b.action)
    assert torch.equal(make_method("OURS-target-previous-action", **SIZES).memory_targets(b), b.prev_action)
    assert torch.equal(make_method("OURS", **SIZES).memory_targets(b), b.action - b.prev_action)
    with pytest.raises(ValueError, match="memory_target must be one of"):
        make_method("OURS", **SIZES).__class__(**SIZES, memory_target="a_t")


def test_default_ours_is_unchanged_by_the_options(make_batch):
    """OURS's default still detaches m_t and predicts the residual: its weights and loss do not move."""
    torch.manual_seed(0)
    plain = make_method("OURS", **SIZES)
    torch.manual_seed(0)
    branch_one = plain.__class__(**SIZES, residual_branches=1, memory_target="residual", stop_gradient=True)
    b = make_batch(b=4, image_size=32)
    assert torch.equal(plain.loss(b)[0], branch_one.loss(b)[0])


class _Counter:
    """A one-dimensional world: observation frames of zeros, ends after 4 steps."""

    def reset(self, seed=None):
        self.t = 0
        return np.zeros((8, 8, 3), np.uint8), {}

    def step(self, action):
        self.t += 1
        return np.zeros((8, 8, 3), np.uint8), 0.0, False, self.t >= 4, {}


class _AddOne(Method):
    name = "add-one"
    reads_previous_action = True

    def forward(self, history, prev_action=None):
        return prev_action + 0.25


def test_a_rollout_gives_a_previous_action_reader_the_action_it_executed():
    policy = _AddOne(history_frames=2, action_dim=1)
    evaluation = rollout_policy(policy.act, _Counter, seeds=[0, 1], history_frames=2, progress=False)
    for rollout in evaluation.rollouts:  # a_{-1} = 0, then each step adds 0.25 to the executed action
        np.testing.assert_allclose(rollout.actions[:, 0], [0.25, 0.5, 0.75, 1.0])


def test_the_paper_table_names_every_ablation_with_its_row():
    table = paper_table("table5_ablations")
    for name, ablation in ABLATIONS.items():
        assert name in table["methods"], name
        assert table["paper_rows"][table["methods"].index(name)] == ablation.paper_row
    assert len(table["methods"]) == len(table["success_mean"]) == len(table["success_std"])


def test_an_ablations_code_hash_covers_the_classes_it_builds_on():
    assert training_code_hash("Keyframe-two-stream") != training_code_hash("BCOH-two-stream")
    assert training_code_hash("OURS-2-branches") != training_code_hash("OURS")


@pytest.mark.parametrize("name", ["Memory-only-residual", "OURS-2-branches", "Keyframe-two-stream"])
def test_the_runner_trains_and_evaluates_an_ablation_on_the_toy_world(tmp_cache, name):
    world = make_world("toy", "smoke")
    run = run_one(world, name, seed=0, progress=False)
    assert run.method == name and run.training.iterations > 0
    assert 0.0 <= run.metrics["success_rate"] <= 1.0
    assert "intervention_change_rate" in run.metrics


def _toy_record(root, method, seed, success, wall=60.0, world="toy"):
    from copycat_lite.records import write_record

    write_record(world=world, method=method, preset="smoke", seed=seed, root=root, command="test", started="now",
                 wall_s=wall, config={}, metrics={"success_rate": success, "mean_return": 100 * success})


def test_ablation_rows_read_the_same_seeds_of_every_variant_beside_the_paper(tmp_path):
    from copycat_lite import reports

    for seed, (ours, memory) in enumerate([(0.8, 0.0), (0.9, 0.1), (0.7, 0.0), (0.2, 0.9)]):
        _toy_record(tmp_path, "OURS", seed, ours)
        _toy_record(tmp_path, "Memory-only-learned", seed, memory)
    rows = {r["method"]: r for r in reports.ablation_rows("smoke", "toy", seeds=(0, 1, 2), root=tmp_path)}
    assert rows["OURS"]["seeds"] == [0, 1, 2] and rows["OURS"]["mean"] == pytest.approx(0.8)  # seed 3 left out
    assert rows["Memory-only-learned"]["paper_mean"] == 0.0 and rows["OURS"]["paper_mean"] == 52.0
    assert rows["OURS-no-stop-gradient"]["mean"] is None and rows["OURS-2-branches"]["paper_std"] is None
    verdicts = {(v["a"], v["b"]): v for v in reports.ablation_verdicts(list(rows.values()))}
    held = verdicts[("OURS", "Memory-only-learned")]
    # 0.8 - 0.033 = 0.767, se = sqrt(0.01/3 + 0.00333/3) = 0.067: held at 2 SE
    assert held["verdict"] == "yes" and held["diff"] == pytest.approx(0.8 - 0.1 / 3)
    assert verdicts[("OURS", "OURS-no-stop-gradient")]["verdict"] == "n/a"
    assert {(a, b) for a, b, _ in reports.ABLATION_CLAIMS} == set(verdicts)
    # the default seeds are the preset's (smoke's toy seeds, 0 and 1)
    default = {r["method"]: r for r in reports.ablation_rows("smoke", "toy", root=tmp_path)}
    assert default["OURS"]["seeds"] == [0, 1]


def test_the_ablation_task_is_where_ours_beats_bcoh_most_clearly_with_every_seed(tmp_path):
    from copycat_lite import reports

    from copycat_lite.presets import get_preset

    assert reports.ablation_task("lite", tasks=["Hopper-v5"], root=tmp_path) is None  # no records, no task
    # Hopper: a clear gain; Walker2d: a larger one, but a seed short of the grid; Ant: a gain inside the noise
    for seed in range(len(get_preset("lite").mujoco.seeds)):
        _lite_return(tmp_path, "Hopper-v5", "OURS", seed, 300 + 10 * seed)
        _lite_return(tmp_path, "Hopper-v5", "BCOH", seed, 200 + 10 * seed)
        _lite_return(tmp_path, "Ant-v5", "OURS", seed, [900, 100, 800, 200, 700][seed])
        _lite_return(tmp_path, "Ant-v5", "BCOH", seed, [500, 400, 300, 600, 450][seed])
        if seed:
            _lite_return(tmp_path, "Walker2d-v5", "OURS", seed, 900 + seed)
            _lite_return(tmp_path, "Walker2d-v5", "BCOH", seed, 100 + seed)
    chosen = reports.ablation_task("lite", tasks=["Hopper-v5", "Walker2d-v5", "Ant-v5"], root=tmp_path)
    assert chosen["task"] == "Hopper-v5" and chosen["z"] == pytest.approx(100 / np.sqrt(2 * 250 / 5))
    assert chosen["holds"]
    # no task passes: the fallback takes the largest positive gap among the full grids, and says it does not hold
    fallback = reports.ablation_task("lite", tasks=["Walker2d-v5", "Ant-v5"], root=tmp_path)
    assert fallback["task"] == "Ant-v5" and not fallback["holds"] and fallback["verdict"] == "unclear"
    for seed in range(len(get_preset("lite").mujoco.seeds)):  # OURS below BCOH everywhere: nothing to take apart
        _lite_return(tmp_path, "Reacher-v5", "OURS", seed, -10.0 - seed)
        _lite_return(tmp_path, "Reacher-v5", "BCOH", seed, -9.0 + seed)
    assert reports.ablation_task("lite", tasks=["Reacher-v5", "Walker2d-v5"], root=tmp_path) is None


def _lite_return(root, task, method, seed, value):
    from copycat_lite.records import write_record

    write_record(world=task, method=method, preset="lite", seed=seed, root=root, command="test", started="now",
                 wall_s=1.0, config={}, metrics={"mean_return": float(value)})


def test_ablation_cost_estimates_from_the_method_each_variant_matches_in_size(tmp_path):
    from copycat_lite import reports

    task = "Hopper-v5"
    for seed, wall in enumerate([600.0, 1000.0]):
        _toy_record(tmp_path, "OURS", seed, 0.5, wall=wall, world=task)
    _toy_record(tmp_path, "BCOH", 0, 0.5, wall=360.0, world=task)
    _toy_record(tmp_path, "OURS-no-stop-gradient", 0, 0.5, wall=700.0, world=task)
    rows = {r["method"]: r for r in reports.ablation_cost("smoke", task, seeds=(0, 1, 2), root=tmp_path)}
    assert rows["OURS-no-stop-gradient"]["recorded"] == 1 and rows["OURS-no-stop-gradient"]["missing"] == 2
    assert rows["OURS-no-stop-gradient"]["estimated_core_h"] == pytest.approx(2 * 800 / 3600)  # OURS's median
    assert rows["Memory-only-learned"]["like"] == "BCOH"
    assert rows["Memory-only-learned"]["estimated_core_h"] == pytest.approx(3 * 360 / 3600)


@pytest.mark.parametrize("name", ["Memory-only-residual", "Memory-only-learned"])
def test_the_toy_analyses_run_on_a_memory_only_controller(tmp_cache, name):
    """Probes, the intervention and Grad-CAM (through sg(m_t)'s values, with gradients) on the one stream it has."""
    from copycat_lite.experiments.analyses import analyse

    (result,) = analyse(make_world("toy", "smoke"), (name,), (0,), write=False, progress=False)
    assert not result["missing"] and result["method"] == name
    metrics = result["metrics"]
    assert 0.0 <= metrics["lead_attribution_share"] <= 1.0
    assert metrics["probe_prev_action_normalised_mse"] >= 0.0


def test_the_intervention_takes_any_policy_with_an_act_of_histories(make_batch):
    """Duck-typed policies (a notebook's hand-made one) need no prev_action; a residual controller gets a_{t-1}."""
    from copycat_lite.analysis.intervention import actions_before_and_after

    class Frames:
        def __init__(self, batch):
            self.batch = batch

        def iterate(self, batch_size=512):
            yield self.batch

    class CurrentFrameMean:
        def act(self, history):
            return history[:, 0].mean(dim=(1, 2, 3), keepdim=False)[:, None].repeat(1, 2).numpy()

    b = make_batch(b=4, image_size=32)
    before, after = actions_before_and_after(CurrentFrameMean(), Frames(b))
    np.testing.assert_allclose(before, after)  # it reads o_t only
    residual = make_method("Memory-only-residual", **SIZES)
    before, _ = actions_before_and_after(residual, Frames(b))
    np.testing.assert_allclose(before, residual.act(b.history, prev_action=b.prev_action))
