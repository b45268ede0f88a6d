"""The analyses of lessons 5 and 6: intervention on histories, probes of a_{t-1}, Grad-CAM attention."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from torch import nn

from copycat_lite.analysis import probe as probe_module
from copycat_lite.analysis.attention import (
    attribution_forward,
    dilate,
    grad_cam,
    gradcam_layers,
    layer_output_size,
    mass_inside,
    method_grad_cam,
    pointing_hits,
)
from copycat_lite.analysis.intervention import (
    continuous_intervention_change,
    expert_residual_scale,
    intervene_history,
    reads_history,
)
from copycat_lite.analysis.probe import frozen_outputs, probe_model, probe_scores
from copycat_lite.data import HistoryBatches
from copycat_lite.methods import BCOH, BCSO, ResidualActionPrediction
from copycat_lite.methods.base import Method

IMAGE = 16




# -- intervention -----------------------------------------------------------------

def test_intervention_replaces_every_history_frame_by_the_current_one_and_nothing_else():
    history = torch.rand(4, 3, 3, IMAGE, IMAGE)
    before = history.clone()
    intervened = intervene_history(history)
    assert intervened.shape == history.shape
    for k in range(history.shape[1]):
        assert torch.equal(intervened[:, k], history[:, 0]), f"frame {k} is not the current frame"
    assert torch.equal(history, before), "the original history must be left untouched"
    intervened[:, 0] += 1.0
    assert torch.equal(history, before), "the intervened history must be a copy, not a view"
    with pytest.raises(ValueError):
        intervene_history(history[0])


class FrameReader(Method):
    """A 'policy' whose action is the mean of one history frame (records every input it is given)."""

    name = "FrameReader"

    def __init__(self, frame: int, history_frames: int = 2):
        super().__init__(history_frames, action_dim=1)
        self.frame, self.seen = frame, []

    def forward(self, history):
        self.seen.append(history.clone())
        return history[:, self.frame].mean(dim=(1, 2, 3))[:, None] * 2 - 1


def test_continuous_intervention_feeds_the_true_and_the_intervened_history(synthetic_demos):
    demos = synthetic_demos((20, 20, 20))
    batches = HistoryBatches(demos, 2)
    reader = FrameReader(frame=1)
    out = continuous_intervention_change(reader, batches, threshold=1e-6, batch_size=len(demos))
    original, intervened = reader.seen
    assert torch.equal(original, next(batches.iterate(len(demos))).history)
    assert torch.equal(intervened, intervene_history(original))
    assert out["states"] == len(demos)
    # rows where o_{t-1} differs from o_t change their action; episode starts (o_{-1} = o_0) cannot
    assert out["change_rate"] == pytest.approx(1 - demos.episode_starts.mean())


def test_a_policy_of_the_current_frame_is_unchanged_by_the_intervention(synthetic_demos):
    torch.manual_seed(0)
    demos = synthetic_demos((20, 20, 20))
    bcso = BCSO(history_frames=2, action_dim=2, image_size=IMAGE, feature_dim=8)
    out = continuous_intervention_change(bcso, HistoryBatches(demos, 2), threshold=1e-9)
    assert not reads_history(bcso) and reads_history(BCOH(2, 2, IMAGE, 8))
    assert out["change_rate"] == 0.0 and out["mean_change"] == 0.0 and out["relative_change"] == 0.0
    assert continuous_intervention_change(FrameReader(frame=1), HistoryBatches(demos, 2), 1e-6)["change_rate"] > 0.5


def test_expert_residual_scale_is_the_median_change_inside_episodes(synthetic_demos):
    demos = synthetic_demos((20, 20, 20))
    inside = ~demos.episode_starts
    expected = np.median(np.linalg.norm(demos.actions[inside] - demos.prev_actions[inside], axis=1))
    assert expert_residual_scale(demos) == pytest.approx(expected)


# -- probes -----------------------------------------------------------------------

def test_the_probe_never_sees_the_validation_split_while_fitting(monkeypatch):
    rng = np.random.default_rng(0)
    train_x, val_x = rng.normal(size=(300, 5)), rng.normal(size=(80, 5)) + 100.0  # validation rows are recognisable
    train_y, val_y = train_x[:, :2] @ np.array([[1.0], [-1.0]]), val_x[:, :1]
    fitted_on = []
    real_fit = probe_module.fit_probe

    def spy(x, y, **kwargs):
        fitted_on.append((np.array(x), np.array(y)))
        return real_fit(x, y, **kwargs)

    monkeypatch.setattr(probe_module, "fit_probe", spy)
    score, probe = probe_scores(train_x, train_y, val_x, val_y, "prev_action", seed=0)
    assert len(fitted_on) == 1
    x_seen, y_seen = fitted_on[0]
    assert np.array_equal(x_seen, train_x) and np.allclose(y_seen, train_y[:, 0])
    assert np.all(np.abs(x_seen) < 50), "a validation row reached the probe's fit"
    # the standardisation uses training statistics only
    np.testing.assert_allclose(probe.regressor_[0].mean_, train_x.mean(axis=0))
    np.testing.assert_allclose(probe.transformer_.mean_, [train_y.mean()])
    # and the fitted probe does not depend on the validation data at all
    _, other = probe_scores(train_x, train_y, -val_x, 3 * val_y, "prev_action", seed=0)
    for a, b in zip(probe.regressor_[1].coefs_, other.regressor_[1].coefs_):
        np.testing.assert_array_equal(a, b)
    assert score.train_rows == 300 and score.val_rows == 80


def test_probe_model_fits_on_the_training_rows_only(synthetic_demos, monkeypatch):
    torch.manual_seed(0)
    train, val = synthetic_demos((20, 20, 20), seed=1), synthetic_demos((20, 20), seed=2)
    model = BCOH(history_frames=2, action_dim=2, image_size=IMAGE, feature_dim=8)
    train_b, val_b = HistoryBatches(train, 2), HistoryBatches(val, 2, first_timestep=3)
    train_features = frozen_outputs(model, train_b)[0]
    sizes = []
    real_fit = probe_module.fit_probe
    monkeypatch.setattr(probe_module, "fit_probe",
                        lambda x, y, **kw: (sizes.append(len(x)), np.testing.assert_array_equal(x, train_features),
                                            real_fit(x, y, **kw))[-1])
    scores = probe_model(model, train_b, val_b)
    assert sizes == [len(train), len(train)]  # one probe per target, both on the training rows
    assert set(scores) == {"prev_action", "action"}
    assert scores["prev_action"].val_rows == len(val_b) < len(val)


def test_a_probe_reads_a_previous_action_that_is_in_the_features():
    rng = np.random.default_rng(3)
    prev = rng.uniform(-1, 1, (1200, 1))
    noise = rng.normal(size=(1200, 6))
    told = np.hstack([prev, noise])
    train, val = slice(0, 900), slice(900, None)
    readable, _ = probe_scores(told[train], prev[train], told[val], prev[val], "prev_action")
    hidden, _ = probe_scores(noise[train], prev[train], noise[val], prev[val], "prev_action")
    assert readable.normalised_mse < 0.1
    assert hidden.normalised_mse > 0.8


# -- Grad-CAM ---------------------------------------------------------------------

def test_grad_cam_maps_have_the_frames_shape_and_are_finite():
    torch.manual_seed(0)
    history = torch.rand(5, 3, 3, 32, 32)
    bcoh = BCOH(history_frames=3, action_dim=2, image_size=32, feature_dim=16)
    ours = ResidualActionPrediction(history_frames=3, action_dim=2, image_size=32, feature_dim=16)
    assert list(gradcam_layers(ours)) == ["policy", "memory"]
    for model in (bcoh, ours):
        for stream in gradcam_layers(model):
            for score in ("norm", 0, 1):
                maps = method_grad_cam(model, history, score=score, stream=stream)
                assert maps.shape == (5, 32, 32)
                assert np.all(np.isfinite(maps)) and np.all(maps >= 0)
    assert layer_output_size(bcoh, "encoder", history) == (8, 8)


def test_ours_memory_map_sees_past_the_stop_gradient_without_changing_the_action():
    torch.manual_seed(0)
    history = torch.rand(4, 3, 3, 32, 32)
    ours = ResidualActionPrediction(history_frames=3, action_dim=1, image_size=32, feature_dim=16).eval()
    with torch.no_grad():
        torch.testing.assert_close(attribution_forward(ours)(history), ours(history))
    with pytest.raises(RuntimeError, match="not have been used in the graph"):  # the stop-gradient hides it
        grad_cam(ours, gradcam_layers(ours)["memory"], history, score=0)
    assert np.abs(method_grad_cam(ours, history, score=0, stream="memory", relu=False)).sum() > 0


class ColourReader(nn.Module):
    """Hand-built: reads how red (or how blue) the frame is, through a 1x1 detector and a 2x2 'last conv'.

    The output depends only on the pixels of that colour: in the test frames, one known region.
    """

    def __init__(self, colour: str):
        super().__init__()
        self.detect = nn.Conv2d(3, 2, 1)
        self.last_conv = nn.Conv2d(2, 2, 2, stride=2, groups=2, bias=False)
        with torch.no_grad():
            wanted = {"red": [1.0, -1.0, -1.0], "blue": [-1.0, -1.0, 1.0]}[colour]
            self.detect.weight[:] = torch.tensor([wanted, [1 / 3, 1 / 3, 1 / 3]])[:, :, None, None]  # colour, brightness
            self.detect.bias.zero_()
            self.last_conv.weight.fill_(0.25)  # a 2x2 average per channel
        self.relu = nn.ReLU()

    def forward(self, frames):
        maps = self.relu(self.last_conv(self.relu(self.detect(frames))))
        return maps[:, 0].sum(dim=(1, 2))[:, None]  # only the colour channel reaches the output


def colour_frames(n=6, seed=0):
    """Grey noise, a red square at rows 4-7 x cols 8-11 and a blue one at rows 10-13 x cols 2-5."""
    rng = np.random.default_rng(seed)
    frames = np.repeat(rng.uniform(0.2, 0.8, (n, 1, 16, 16)), 3, axis=1)
    red, blue = np.zeros((16, 16), bool), np.zeros((16, 16), bool)
    red[4:8, 8:12], blue[10:14, 2:6] = True, True
    frames[:, :, red] = np.array([0.9, 0.1, 0.1])[None, :, None]
    frames[:, :, blue] = np.array([0.1, 0.1, 0.9])[None, :, None]
    return torch.tensor(frames, dtype=torch.float32), red, blue


def test_attribution_concentrates_on_the_region_the_output_depends_on():
    frames, red, blue = colour_frames()
    for colour, region, other in (("red", red, blue), ("blue", blue, red)):
        model = ColourReader(colour)
        elsewhere = frames.clone()
        elsewhere[:, :, ~region] = torch.rand(int((~region).sum()))  # any change outside the region...
        with torch.no_grad():
            torch.testing.assert_close(model(elsewhere), model(frames))  # ...leaves the output alone
        maps = grad_cam(model, model.relu, frames, score=0)
        assert maps.shape == (6, 16, 16) and np.all(np.isfinite(maps))
        masks = np.broadcast_to(region, maps.shape)
        share, chance = mass_inside(maps, masks)
        assert np.all(share > 0.75), f"{colour}: only {share.min():.2f} of the attribution on its region"
        assert np.all(chance == region.mean())
        assert mass_inside(maps, np.broadcast_to(other, maps.shape))[0].max() < 0.05
        assert pointing_hits(maps, masks).all()


def test_mass_inside_dilate_and_pointing_on_known_maps():
    maps = np.zeros((2, 4, 4))
    maps[0, 1, 1], maps[0, 3, 3] = 3.0, 1.0  # three quarters on the mask
    maps[0, 0, 0] = -5.0  # negative attribution is not mass
    masks = np.zeros((2, 4, 4), bool)
    masks[:, 1, 1] = True
    share, chance = mass_inside(maps, masks)
    assert share[0] == pytest.approx(0.75) and np.isnan(share[1])  # an all-zero map has no share
    assert chance == pytest.approx([1 / 16, 1 / 16])
    assert pointing_hits(maps, masks).tolist() == [True, False]
    grown = dilate(masks, 1)
    assert grown[0].sum() == 9 and grown[0, 0, 0] and not grown[0, 3, 3]


# -- the toy world's frames -------------------------------------------------------

def test_lead_frames_replay_the_validation_demonstrations(tmp_cache):
    from copycat_lite import get_preset
    from copycat_lite.analysis.lead import (
        lead_attribution,
        lead_frames,
        toy_validation_seeds,
    )
    from copycat_lite.data.collect import toy_demonstrations
    from copycat_lite.worlds.toy import COLORS, FREE_GAP

    settings = replace(get_preset("smoke").toy, train_episodes=2, val_episodes=1)
    _, val = toy_demonstrations(settings, progress=False, verbose=False)
    frames = lead_frames(settings, first_timestep=0)
    assert len(frames.masks) > 0 and frames.masks.any(axis=(1, 2)).all()
    assert set(frames.episode_seeds.tolist()) == set(toy_validation_seeds(settings))
    # the very frames, actions and hidden state of the validation demonstrations (one episode: t indexes its rows)
    current = (frames.history[:, 0].permute(0, 2, 3, 1).numpy() * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(current, val.frames[frames.timesteps])
    np.testing.assert_allclose(frames.expert_actions, val.actions[frames.timesteps, 0])
    np.testing.assert_allclose(frames.speeds, val.state["speed"][frames.timesteps], rtol=1e-6)
    np.testing.assert_allclose(frames.gaps, val.state["gap"][frames.timesteps], rtol=1e-6)
    np.testing.assert_allclose(frames.closing_speeds, val.state["closing_speed"][frames.timesteps], atol=1e-6)
    assert frames.history.shape[1] == settings.history_frames
    # the masks mark the lead car: every pixel it covers fully is in the mask, every mask pixel is mostly its
    # orange (red well above blue: no road, kerb, grass, dash or ego pixel is; the red lamp sits beside the road)
    rgb = current.astype(int)
    full = (rgb == np.array(COLORS["lead"])).all(axis=-1)
    assert full.any() and not (full & ~frames.masks).any()
    assert np.all((rgb[..., 0] - rgb[..., 2])[frames.masks] > 40)
    # braking rows: the expert brakes for the lead car (in the lane), and there are frames where it does not
    assert frames.braking.any() and not frames.braking.all()
    assert np.all(frames.expert_actions[frames.braking] < 0) and np.all(frames.gaps[frames.braking] < FREE_GAP)
    # the attribution of a model on those rows: chance is the lead car's share of the frame
    torch.manual_seed(0)
    model = BCOH(history_frames=settings.history_frames, action_dim=1, image_size=settings.image_size,
                 feature_dim=8).eval()
    rows = np.flatnonzero(frames.braking)[:6]
    found = lead_attribution(model, frames, rows, score="brake")
    assert found["frames"] == len(rows) and found["pixel_share"] == pytest.approx(frames.masks[rows].mean())
    assert found["neighbourhood_pixel_share"] >= found["pixel_share"]


# -- the command's bookkeeping ----------------------------------------------------

def test_mujoco_analysis_without_weights_names_the_sweep(tmp_cache):
    from copycat_lite.experiments.analyses import analyse
    from copycat_lite.experiments.runner import MissingModelError
    from copycat_lite.experiments.worlds import make_world

    with pytest.raises(MissingModelError, match="copycat_lite sweep --preset smoke --worlds Hopper-v5"):
        analyse(make_world("Hopper-v5", "smoke"), methods=("BCOH",), seeds=(0,), write=False, progress=False)


def test_ordering_verdicts_and_table4_follow_the_records():
    from copycat_lite import reports

    def record(method, seed, change, probe_mse):
        return {"method": method, "seed": seed, "metrics": {
            "intervention_change_rate": change, "probe_prev_action_mse": probe_mse, "reads_history": True,
            "probe_prev_action_normalised_mse": probe_mse * 10, "probe_action_normalised_mse": 0.1}}

    records = [record("BCOH", s, 0.9 + 0.01 * s, 0.02) for s in range(3)]
    records += [record("Keyframe", s, 0.5 + 0.01 * s, 0.02 + 0.001 * (s - 1)) for s in range(3)]
    records += [record("OURS", s, 0.95, 0.5) for s in range(3)]
    verdicts = [r["verdict"] for r in reports.ordering_verdicts(records)]
    # change: Keyframe below BCOH, OURS above Keyframe; probe: Keyframe vs BCOH within the seeds' spread, OURS above
    assert verdicts == ["holds", "reversed", "too close", "holds"]
    table = reports.table4_markdown(records, "test")
    paper = reports.paper_table4()
    assert f"| {paper['BCOH']['change_percent']} | {paper['BCOH']['probe_mse_x1e-2']} |" in table
    assert "| OURS | 95.0 ± 0.0 | 50.00 ± 0.00 |" in table


def test_a_retrained_model_is_compared_with_its_record_without_timings():
    from copycat_lite.experiments.analyses import compare_with_record

    record = {"metrics": {"success_rate": 0.5, "train_s": 10.0, "val_action_mse": 0.1}}
    assert compare_with_record({"success_rate": 0.5, "train_s": 3.0, "val_action_mse": 0.1}, record) == []
    assert compare_with_record({"success_rate": 0.6, "train_s": 3.0, "val_action_mse": 0.1}, record) == ["success_rate"]
    assert compare_with_record({}, None) == ["<no training record>"]


def test_toy_conditions_table_shows_nocrash_grid_from_the_records(tmp_path):
    from copycat_lite import reports
    from copycat_lite.records import write_record

    def record(method, seed, metrics):
        write_record(world="toy", method=method, preset="smoke", seed=seed, metrics=metrics, config={},
                     command="test", started="now", wall_s=0.0, root=tmp_path, machine={})

    def grid(regular, dense):  # the same success rates in every condition, a little less in each held-out one
        found = {"regular_success_rate": regular, "dense_success_rate": dense, "success_rate": 0.5}
        for k, condition in enumerate(("new_weather", "new_town", "new_town_weather"), start=1):
            found[f"{condition}_regular_success_rate"] = regular - 0.1 * k
            found[f"{condition}_dense_success_rate"] = dense - 0.1 * k
        return found

    record("OURS", 0, grid(0.9, 0.6))
    record("OURS", 1, grid(0.7, 0.4))
    record("BCOH", 0, {"regular_success_rate": 0.5, "dense_success_rate": None})  # no held-out runs, no dense episode
    table = reports.toy_conditions_table("smoke", root=tmp_path)
    head, rule, *rows = table.splitlines()
    assert head == ("| method | training, regular | training, dense | new weather, regular | new weather, dense | "
                    "new town, regular | new town, dense | new town & weather, regular | new town & weather, dense "
                    "| seeds |")
    assert rule.count("---") == 10
    assert rows[0] == "| BCOH | 50.0 | – | – | – | – | – | – | – | 1 |"  # the tables' method order; one seed, no spread
    assert rows[1] == ("| OURS | 80.0 ± 14.1 | 50.0 ± 14.1 | 70.0 ± 14.1 | 40.0 ± 14.1 | 60.0 ± 14.1 | 30.0 ± 14.1 | "
                       "50.0 ± 14.1 | 20.0 ± 14.1 | 2 |")
    cells = reports.toy_conditions_rows("smoke", root=tmp_path, methods=["OURS"])
    assert len(cells) == 8 and {c["method"] for c in cells} == {"OURS"}
    new_town_dense = next(c for c in cells if c["condition"] == "new_town" and c["traffic"] == "dense")
    assert new_town_dense["mean"] == pytest.approx(0.3) and new_town_dense["std"] == pytest.approx(0.1414, abs=1e-4)
    assert new_town_dense["n"] == 2
    bcoh = reports.toy_conditions_rows("smoke", root=tmp_path, methods=["BCOH"])
    assert [(c["mean"], c["n"]) for c in bcoh[:2]] == [(0.5, 1), (None, 0)]
    assert reports.toy_conditions_table("smoke", root=tmp_path / "empty") == "_no records_"


def test_reward_tables_show_returns_below_100_with_one_decimal():
    from copycat_lite import reports

    def row(task, method, mean, std, paper=None):
        return {"task": task, "method": method, "mean": mean, "std": std, "seeds": 2 if mean is not None else 0,
                "paper_mean": paper, "paper_std": None if paper is None else 5.0}

    text = reports.format_reward_table([row("Reacher-v5", "OURS", -9.04, 0.31, -62.0),
                                        row("Hopper-v5", "OURS", 81.6, 18.4, 894.0),
                                        row("Reacher-v5", "BCSO", None, None), row("Hopper-v5", "BCSO", None, None)])
    assert "| OURS | -9.0 ± 0.3 (n=2) | -62.0 ± 5.0 | 82 ± 18 (n=2) | 894 ± 5 |" in text  # Hopper's paper sets its scale
    assert "| BCSO | n/a | n/a | n/a | n/a |" in text
    assert reports.return_digits([None, -8.7, 99.9]) == 1 and reports.return_digits([-100.0]) == 0


def test_one_seed_is_shown_without_a_spread():
    """A cell of one seed has no standard deviation; "± 0" would read as a spread of zero (Humanoid's grid fills
    cell by cell, so lesson 04 prints such cells)."""
    from copycat_lite import reports
    from copycat_lite.records import Summary, format_summary, markdown_table

    assert format_summary(Summary(1089.6, 0.0, 1), 0) == "1090"
    assert format_summary(Summary(0.0123, 0.004, 3), 2, scale=100) == "1.23 ± 0.40"
    row = {"task": "Humanoid-v5", "method": "OURS", "mean": 1089.6, "std": 0.0, "seeds": 1,
           "paper_mean": 372.0, "paper_std": 20.0}
    assert "| OURS | 1090 (n=1) | 372 ± 20 |" in reports.format_reward_table([row])
    table = markdown_table({"OURS": {"ret": Summary(5.0, 0.0, 1), "mse": Summary(2.0, 0.5, 2)}})
    assert "| OURS | 5.0 (n=1) | 2.0 ± 0.5 | 2 |" in table


def test_live_mujoco_models_are_the_presets_runs_trained_once_and_kept(tmp_cache, monkeypatch):
    from copycat_lite.experiments import analyses
    from copycat_lite.paths import model_path

    torch.set_num_threads(1)
    task, methods = "HalfCheetah-v5", ("BCSO", "BCOH")
    standin = analyses.mujoco_live_models(task, methods, 0, "smoke", progress=False)
    assert standin.source.startswith("smoke models trained now") and not model_path("smoke", task, "BCOH", 0).exists()
    recorded = {}

    def record_of(world, method, seed):  # BCOH has a committed record that says another MSE; BCSO none
        return recorded.get(method)

    monkeypatch.setattr(analyses, "training_record", record_of)
    recorded["BCOH"] = {"metrics": {"val_action_mse": -1.0}}
    live = analyses.mujoco_live_models(task, methods, 0, "smoke", progress=False, train_missing=True)
    assert "BCSO, BCOH trained now, as the sweep trains them" in live.source
    assert "BCOH (" in live.source and "val_action_mse" in live.source  # the re-made run that differs, by metric
    assert "no committed record of BCSO" in live.source
    assert all(model_path("smoke", task, m, 0).exists() for m in methods)  # kept for the next run
    again = analyses.mujoco_live_models(task, methods, 0, "smoke", progress=False)
    assert again.source.endswith("from the cache")
    for m in methods:
        for a, b in zip(live.models[m].state_dict().values(), again.models[m].state_dict().values(), strict=True):
            assert torch.equal(a, b)
