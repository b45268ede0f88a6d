"""The exercise checks' machinery (``copycat_lite.checks``): the package's step switched off, random cases,
hidden references, and lesson 01's checks on right and wrong functions outside the notebook."""

import re
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from copycat_lite import checks, get_preset, records
from copycat_lite.analysis import action_change, attention, information, intervention
from copycat_lite.methods import keyframe, make_method, networks, ours
from copycat_lite.methods.ours import ResidualActionPrediction
from copycat_lite.reports import verdicts

ORIGINAL_RESIDUAL_TARGET = ours.residual_target
ORIGINAL_STREAMS = ResidualActionPrediction.__dict__["streams"]
ORIGINAL_CONDITIONAL_ENTROPY = information.conditional_entropy


def test_forbidden_switches_a_function_off_and_restores_it_after_an_error():
    with pytest.raises(ZeroDivisionError):
        with checks.forbidden(("copycat_lite.methods.ours", "residual_target"), step="the residual target"):
            with pytest.raises(checks.ForbiddenCall, match="The residual target is this exercise's work"):
                ours.residual_target(torch.ones(1), torch.zeros(1))
            raise ZeroDivisionError
    assert ours.residual_target is ORIGINAL_RESIDUAL_TARGET
    assert sys.modules["copycat_lite.methods"].residual_target is ORIGINAL_RESIDUAL_TARGET
    assert checks.machinery._student_code_running == 0


def test_forbidden_reaches_every_package_module_holding_the_function():
    # copycat_lite.methods re-exports residual_target; ours.py's memory_feature calls its own import of stack_frames
    model = ResidualActionPrediction(history_frames=2, action_dim=1, image_size=8, feature_dim=4)
    with pytest.raises(checks.ForbiddenCall, match="carried on"):  # the calls below catch their errors
        with checks.forbidden(("copycat_lite.methods.networks", "stack_frames"), step="stacking the frames"):
            with pytest.raises(checks.ForbiddenCall):
                ours.stack_frames(torch.zeros(1, 2, 3, 8, 8))
            with pytest.raises(checks.ForbiddenCall):
                model.memory_feature(torch.zeros(1, 2, 3, 8, 8))
    assert ours.stack_frames is networks.stack_frames
    model.memory_feature(torch.zeros(1, 2, 3, 8, 8))


def test_forbidden_catches_aliases_in_a_namespace_and_restores_them():
    model = ResidualActionPrediction(history_frames=2, action_dim=1, image_size=8, feature_dim=4)
    namespace = {"residual_target": ours.residual_target, "target_alias": ours.residual_target,
                 "bound_streams": model.streams, "other": len}
    with pytest.raises(checks.ForbiddenCall, match="carried on"):  # the calls below catch their errors
        with checks.forbidden(("copycat_lite.methods.ours", "residual_target"),
                              (ResidualActionPrediction, "streams"), step="OURS's pieces", namespace=namespace):
            for name in ("residual_target", "target_alias", "bound_streams"):
                with pytest.raises(checks.ForbiddenCall, match="OURS's pieces"):
                    namespace[name](torch.zeros(1, 2, 3, 8, 8), torch.zeros(1, 1))
            with pytest.raises(checks.ForbiddenCall):
                model.streams(torch.zeros(1, 2, 3, 8, 8))
            with pytest.raises(checks.ForbiddenCall):
                model(torch.zeros(1, 2, 3, 8, 8))  # forward calls streams
            assert namespace["other"] is len
    assert namespace["residual_target"] is namespace["target_alias"] is ORIGINAL_RESIDUAL_TARGET
    assert namespace["bound_streams"].__func__ is ORIGINAL_STREAMS
    assert ResidualActionPrediction.__dict__["streams"] is ORIGINAL_STREAMS
    assert model(torch.zeros(1, 2, 3, 8, 8)).shape == (1, 1)


def test_an_inherited_method_is_restored_as_inherited():
    class Child(ResidualActionPrediction):
        pass

    with checks.forbidden((Child, "streams"), step="OURS's forward"):
        assert "streams" in vars(Child)
    assert "streams" not in vars(Child) and Child.streams is ORIGINAL_STREAMS


def test_a_forbidden_call_caught_by_the_student_still_fails():
    def sneaky(action, prev):
        try:
            return ours.residual_target(action, prev)
        except checks.ForbiddenCall:
            return action - prev

    with pytest.raises(checks.ForbiddenCall, match="carried on"):
        with checks.forbidden(("copycat_lite.methods.ours", "residual_target"), step="the residual target"):
            sneaky(torch.ones(2), torch.zeros(2))
    assert ours.residual_target is ORIGINAL_RESIDUAL_TARGET


def test_hidden_references_refuse_to_run_inside_the_students_code():
    history = torch.rand(2, 3, 1, 4, 4)
    assert torch.equal(checks.lesson01._stacked(history), history.flatten(1, 2))
    with checks.forbidden(("copycat_lite.methods.networks", "stack_frames"), step="stacking the frames"):
        with pytest.raises(checks.ForbiddenCall, match="the check's own answer"):
            checks.lesson01._stacked(history)


def test_random_sizes_differ_within_a_draw_and_between_runs():
    for _ in range(50):
        drawn = checks.sizes(checks.new_rng(), 2, 6, 6)
        assert len(drawn) == 6 and len(set(drawn)) >= 2 and all(2 <= k <= 6 for k in drawn)
    assert checks.sizes(checks.new_rng(), 3, 3, 4) == [3, 3, 3, 3]
    draws = {tuple(checks.history_shapes(checks.new_rng())) for _ in range(5)}
    assert len(draws) > 1, "two runs of a check drew the same cases"
    a, b = checks.random_frames(checks.new_rng(), 2, 3), checks.random_frames(checks.new_rng(), 2, 3)
    assert a.dtype == torch.float32 and not torch.equal(a, b)


def test_seeded_leaves_torchs_generator_as_it_was():
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    checks.seeded(checks.new_rng(), lambda: torch.nn.Linear(4, 4))
    assert torch.equal(torch.rand(3), expected)


# Lesson 01's checks, outside the notebook: the right answers pass, wrong ones fail with messages that say what
# is wrong, and no message names a package function.

def my_stack(history):
    return history.flatten(1, 2)


def my_ours_forward(model, history):
    memory = model.memory_encoder(my_stack(history))
    action = model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory.detach()], dim=1))
    return action, model.residual_head(memory)


def my_residual_target(action, prev_action):
    return action - prev_action


def my_ours_loss(model, batch):
    action, residual = my_ours_forward(model, batch.history)
    return (torch.mean((residual - my_residual_target(batch.action, batch.prev_action)) ** 2)
            + torch.mean((action - batch.action) ** 2))


def my_intervention(history):
    return history[:, :1].repeat(1, history.shape[1], 1, 1, 1)


def my_copycat_mse(val_demos, settings):
    rows = val_demos.timesteps >= settings.takeover_step
    return float(np.mean((val_demos.actions[rows] - val_demos.prev_actions[rows]) ** 2))


SETTINGS = get_preset("smoke").toy
RIGHT = [(checks.check_stack, my_stack), (checks.check_ours_forward, my_ours_forward),
         (checks.check_residual_target, my_residual_target), (checks.check_ours_loss, my_ours_loss),
         (checks.check_intervention, my_intervention), (checks.check_copycat_mse, my_copycat_mse)]


def run(check, function):
    return check(function, SETTINGS) if check is checks.check_copycat_mse else check(function)


@pytest.mark.parametrize("check, function", RIGHT, ids=[c.__name__ for c, _ in RIGHT])
def test_lesson_01_checks_pass_the_right_answers(check, function, capsys):
    for _ in range(3):  # new random cases each time
        run(check, function)
    assert capsys.readouterr().out.count("correct: ") == 3


def no_grad_forward(model, history):
    memory = model.memory_encoder(my_stack(history))
    action = model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory], dim=1))
    return action, model.residual_head(memory)


WRONG = [
    (checks.check_stack, lambda h: h.flip(1).flatten(1, 2), "the frames are in the wrong order: o_t"),
    (checks.check_stack, lambda h: h.transpose(1, 2).flatten(1, 2), "interleaved"),
    (checks.check_stack, lambda h: torch.cat([h[:, 0], h[:, 1]], dim=1), "read them from the history's shape"),
    (checks.check_ours_forward, no_grad_forward, "stop-gradient"),
    (checks.check_ours_forward, lambda m, h: my_ours_forward(m, h)[::-1], "the pair is the wrong way round"),
    (checks.check_residual_target, lambda a, p: p - a, "the sign is the wrong way round"),
    (checks.check_ours_loss, lambda m, b: torch.mean((my_ours_forward(m, b.history)[0] - b.action) ** 2),
     "only the action's error"),
    (checks.check_intervention, lambda h: h[:, :1].repeat(1, 3, 1, 1, 1), "K (here"),
    (checks.check_intervention, lambda h: h[:, :1].expand_as(h), "(a view)"),
    (checks.check_intervention, lambda h: h[:, -1:].repeat(1, h.shape[1], 1, 1, 1), "oldest frame"),
    (checks.check_copycat_mse, lambda d, s: float(np.mean((d.actions - d.prev_actions) ** 2)),
     "rows before the takeover step"),
    (checks.check_copycat_mse, lambda d, s: 0.01, "the takeover step changes from case to case"),
]
PACKAGE_NAMES = ("stack_frames", "streams", "memory_feature", "residual_target", "intervene_history",
                 "repeat_baseline", ".loss", "copycat_lite")


@pytest.mark.parametrize("check, function, says", WRONG, ids=[f"{c.__name__}-{s[:20]}" for c, _, s in WRONG])
def test_lesson_01_checks_say_what_is_wrong_and_name_no_package_function(check, function, says):
    for _ in range(3):
        with pytest.raises(checks.CheckFailed) as failed:
            run(check, function)
        assert says in str(failed.value)
        assert not any(name in str(failed.value) for name in PACKAGE_NAMES), str(failed.value)


SHORTCUTS = [
    (checks.check_stack, lambda h: networks.stack_frames(h)),
    (checks.check_stack, lambda h: ours.stack_frames(h)),
    (checks.check_ours_forward, lambda m, h: m.streams(h)),
    (checks.check_ours_forward, lambda m, h: (m(h), m.residual_head(m.memory_feature(h)))),
    (checks.check_residual_target, lambda a, p: ours.residual_target(a, p)),
    (checks.check_ours_loss, lambda m, b: m.loss(b)[0]),
    (checks.check_intervention, lambda h: intervention.intervene_history(h)),
    (checks.check_copycat_mse, lambda d, s: 0.0 * ours.residual_target(torch.zeros(1), torch.zeros(1)).item()),
]


@pytest.mark.parametrize("check, function", SHORTCUTS, ids=[f"{c.__name__}-{i}" for i, (c, _) in enumerate(SHORTCUTS)])
def test_lesson_01_checks_refuse_the_packages_own_step(check, function):
    with pytest.raises(checks.ForbiddenCall, match="is this exercise's work"):
        run(check, function)
    assert ours.residual_target is ORIGINAL_RESIDUAL_TARGET and ResidualActionPrediction.streams is ORIGINAL_STREAMS


# Lessons 07 and 05's checks, outside the notebooks: the same three properties.


def streams_without_stop_gradient(model, history):
    memory = model.memory_feature(history)
    return model.policy_head(torch.cat([model.policy_encoder(history[:, 0]), memory], dim=1)), model.residual_head(memory)


def branch_targets(actions, timesteps, m):
    out = np.zeros((len(actions), m, actions.shape[1]), np.float32)
    for i in range(1, m + 1):
        earlier = np.zeros_like(actions)
        inside = timesteps >= i
        earlier[inside] = actions[np.flatnonzero(inside) - i]
        out[:, i - 1] = actions - earlier
    return out


def verdict(a, b, ddof=1, ses=2.0, one_side=False):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if (len(a) if one_side else min(len(a), len(b))) < 3:
        return "n/a"
    se = np.sqrt(np.var(a, ddof=ddof) / len(a) + np.var(b, ddof=ddof) / len(b))
    diff = a.mean() - b.mean()
    return "yes" if diff > ses * se else "no" if diff < -ses * se else "unclear"


def still_past(history, k, first=1, last=None):
    out = history.clone()
    out[:, first: (k + 1 if last is None else last)] = history[:, :1]
    return out


def distances(model, batches, norm=2, batches_of=512, only_first=False):
    d = []
    for b in batches.iterate(batches_of):
        d.append(np.linalg.norm(model.act(intervention.intervene_history(b.history)) - model.act(b.history), ord=norm,
                                axis=1))
        if only_first:
            break
    return np.concatenate(d)


def change_rates(model, batches, thresholds, **kwargs):
    d = distances(model, batches, **kwargs)
    return np.array([np.mean(d > t) for t in thresholds])


def leak(features, prev_action, rng, noise=0.05, variance=False):
    scale = np.sqrt(noise) if variance else noise
    return np.concatenate([features, prev_action + rng.normal(0, scale, prev_action.shape)], axis=1)


RIGHT_05_07 = [(checks.check_streams_without_stop_gradient, streams_without_stop_gradient),
               (checks.check_branch_targets, branch_targets), (checks.check_verdict, verdict),
               (checks.check_still_past, still_past), (checks.check_change_rates, change_rates),
               (checks.check_leak_previous_action, leak),
               (checks.check_leak_previous_action, lambda f, p, rng: leak(f, p, rng).astype(np.float32))]


@pytest.mark.parametrize("check, function", RIGHT_05_07, ids=[c.__name__ for c, _ in RIGHT_05_07])
def test_lesson_05_and_07_checks_pass_the_right_answers(check, function, capsys):
    for _ in range(3):
        check(function)
    assert capsys.readouterr().out.count("correct: ") == 3


WRONG_05_07 = [
    (checks.check_streams_without_stop_gradient, my_ours_forward, "no stop-gradient"),
    (checks.check_streams_without_stop_gradient, lambda m, h: streams_without_stop_gradient(m, h)[::-1],
     "the pair is the wrong way round"),
    (checks.check_branch_targets, lambda a, t, m: np.stack([a - np.roll(a, i, axis=0) for i in range(1, m + 1)], 1),
     "leak into the first steps"),
    (checks.check_branch_targets, lambda a, t, m: -branch_targets(a, t, m), "the sign is the wrong way round"),
    (checks.check_branch_targets, lambda a, t, m: branch_targets(a, t, 4), "read them from the inputs"),
    (checks.check_branch_targets, lambda a, t, m: branch_targets(a, t, m)[:, ::-1], "reverse order"),
    (checks.check_verdict, lambda a, b: verdict(a, b, ddof=0), "sample"),
    (checks.check_verdict, lambda a, b: verdict(a, b, ses=1.0), "two standard errors"),
    (checks.check_verdict, lambda a, b: verdict(a, b, one_side=True), "fewer than three seeds"),
    (checks.check_verdict, lambda a, b: {"yes": "no", "no": "yes"}.get(verdict(a, b), verdict(a, b)),
     "wrong way round"),
    (checks.check_verdict, lambda a, b: "n/a" if min(len(a), len(b)) < 3 else "unclear", "compare mean(a) - mean(b)"),
    (checks.check_verdict, lambda a, b: verdict(a, b, ses=2.2), "two standard errors exactly"),
    (checks.check_verdict, lambda a, b: verdict(a, b, ses=1.9), "two standard errors exactly"),
    (checks.check_verdict, lambda a, b: verdict(a, b, ses=1.96), "two standard errors exactly"),  # the normal's 97.5%
    (checks.check_verdict, lambda a, b: verdict(a, b, ses=1.99), "two standard errors exactly"),
    (checks.check_verdict, lambda a, b: verdict(a, b, ses=2.01), "two standard errors exactly"),
    (checks.check_still_past, lambda h, k: still_past(h, k, last=k), "one frame too few"),
    (checks.check_still_past, lambda h, k: still_past(h, k, last=k + 2), "one frame too many"),
    (checks.check_still_past, lambda h, k: h[:, :1].expand_as(h) if k else h, "return a new tensor"),
    (checks.check_still_past, lambda h, k: still_past(h, min(k, 3))[:, :4], "read K from the history"),
    (checks.check_change_rates, lambda m, b, t: np.array([np.mean(distances(m, b) >= x) for x in t]), "strictly"),
    (checks.check_change_rates, lambda m, b, t: change_rates(m, b, t, only_first=True), "first batch"),
    (checks.check_change_rates, lambda m, b, t: change_rates(m, b, t, norm=1), "sum of absolute changes"),
    (checks.check_change_rates, lambda m, b, t: change_rates(m, b, t) * len(b), "a count of states"),
    (checks.check_leak_previous_action, lambda f, p, rng: leak(f, p, rng, noise=0.5), "measured over the rows"),
    (checks.check_leak_previous_action, lambda f, p, rng: leak(f, p, rng, variance=True), "variance 0.05"),
    (checks.check_leak_previous_action, lambda f, p, rng: leak(f, p, rng, noise=0), "without noise"),
    (checks.check_leak_previous_action, lambda f, p, rng: leak(f, np.zeros_like(p), rng), "do not follow"),
    (checks.check_leak_previous_action, lambda f, p, rng: leak(f, p[::-1], rng), "do not follow"),
    (checks.check_leak_previous_action, lambda f, p, rng: np.concatenate([p, f], axis=1), "comes first"),
]
NAMES_05_07 = ("streams", "memory_feature", "memory_targets", "previous_actions", "two_sample_verdict",
               "intervene_history", "intervention_distances", "continuous_intervention_change", "copycat_lite")


@pytest.mark.parametrize("check, function, says", WRONG_05_07,
                         ids=[f"{c.__name__}-{i}" for i, (c, _, _) in enumerate(WRONG_05_07)])
def test_lesson_05_and_07_checks_say_what_is_wrong_and_name_no_package_function(check, function, says):
    assert_says_what_is_wrong(check, function, says, NAMES_05_07)


def assert_says_what_is_wrong(check, function, says, names):
    """Three runs of ``check`` on a wrong ``function``: each fails saying ``says``, and names none of ``names``."""
    for _ in range(3):
        with pytest.raises(checks.CheckFailed) as failed:
            check(function)
        assert says in str(failed.value)
        assert not any(name in str(failed.value) for name in names), str(failed.value)


def package_branch_targets(a, t, m):
    past = keyframe.previous_actions(SimpleNamespace(actions=a, timesteps=t), m, np.arange(len(a)))
    return a[:, None] - past.reshape(len(a), m, -1)


def switched_streams(model, history):
    model.stop_gradient = False
    return model.streams(history)


SHORTCUTS_05_07 = [
    (checks.check_streams_without_stop_gradient, switched_streams, {}),
    (checks.check_branch_targets, package_branch_targets, {}),
    (checks.check_verdict, lambda a, b: verdicts.two_sample_verdict(np.asarray(a), np.asarray(b), None, 2.0)["verdict"],
     {}),
    (checks.check_still_past, lambda h, k: intervention.intervene_history(h), {}),
    (checks.check_change_rates, lambda m, b, t: [np.mean(intervention.intervention_distances(m, b) > x) for x in t], {}),
    (checks.check_change_rates,
     lambda m, b, t: [intervention.continuous_intervention_change(m, b, x + 1e-9)["change_rate"] for x in t], {}),
]


@pytest.mark.parametrize("check, function, _", SHORTCUTS_05_07,
                         ids=[f"{c.__name__}-{i}" for i, (c, _, _) in enumerate(SHORTCUTS_05_07)])
def test_lesson_05_and_07_checks_refuse_the_packages_own_step(check, function, _):
    with pytest.raises(checks.ForbiddenCall, match="is this exercise's work"):
        check(function)
    assert ResidualActionPrediction.streams is ORIGINAL_STREAMS


def test_an_alias_in_the_notebook_of_the_verdict_is_refused_and_restored():
    namespace = {"judge": verdicts.two_sample_verdict}

    def aliased(a, b):
        return namespace["judge"](np.asarray(a), np.asarray(b), None, 2.0)["verdict"]

    with pytest.raises(checks.ForbiddenCall):
        checks.check_verdict(aliased, namespace=namespace)
    assert namespace["judge"] is verdicts.two_sample_verdict


def test_the_verdict_cases_sit_where_each_slip_shows():
    rng = checks.new_rng()
    for _ in range(50):
        a, b = checks.lesson07._seed_case(rng, "sample std")
        assert verdict(a, b) == "unclear" and verdict(a, b, ddof=0) != "unclear"
        a, b = checks.lesson07._seed_case(rng, "one SE")
        assert verdict(a, b) == "unclear" and verdict(a, b, ses=1.0) != "unclear"
        a, b = checks.lesson07._seed_case(rng, "few seeds of b")
        assert len(b) == 2 and verdict(a, b, one_side=True) != "n/a"
        # either side of two standard errors, within 2.3: a threshold of 1.97 or 2.03 already gives another verdict
        a, b = checks.lesson07._seed_case(rng, "a hair over two")
        assert verdict(a, b) in ("yes", "no") and verdict(a, b, ses=2.03) == "unclear"
        a, b = checks.lesson07._seed_case(rng, "just over two")
        assert verdict(a, b) in ("yes", "no") and verdict(a, b, ses=2.3) == "unclear"
        a, b = checks.lesson07._seed_case(rng, "a hair under two")
        assert verdict(a, b) == "unclear" and verdict(a, b, ses=1.99) != "unclear"
        a, b = checks.lesson07._seed_case(rng, "a hair over two")
        assert verdict(a, b, ses=2.01) == "unclear"


# Lessons 02, 03, 04 and 06's checks, outside the notebooks: the same three properties.

def chain_terms(p):
    h = information.entropy
    return [h(p, (0,)), h(p, (0, 1)) - h(p, (0,)), h(p, (0, 1, 2)) - h(p, (0, 1))]


def two_coordinate_covariance(rho, sigma, noise, reads="a_prev"):
    s = np.sqrt(1 - rho ** 2)
    m2 = [1.0, 0.0, 0.0, noise] if reads == "a_prev" else [rho, s, 0.0, noise]
    mixing = np.array([[0.0, 1.0, sigma, 0.0], m2, [1.0, 0.0, 0.0, 0.0], [rho, s, 0.0, 0.0], [rho - 1, s, 0.0, 0.0]])
    return mixing @ mixing.T


TIGHT = (np.full((2, 2, 3), 0.0), np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
for _m in range(2):
    for _i in range(2):
        TIGHT[0][_m, _i, _i + _m] = 0.25
LOOSE = (np.full((2, 2, 1), 0.25), np.array([0.0, 1.0]), np.array([0.0]))


def test_lesson_02_tight_and_loose_check():
    checks.check_tight_and_loose(TIGHT, LOOSE)
    for tight, loose, says in ((TIGHT, TIGHT, "(b) the bound is loose by less"), (LOOSE, LOOSE, "(a) the bound is not"),
                               ((2 * TIGHT[0], *TIGHT[1:]), LOOSE, "add up to 1"),
                               ((TIGHT[0], TIGHT[1][:1], TIGHT[2]), LOOSE, "one value per index")):
        with pytest.raises(checks.CheckFailed, match=re.escape(says)):
            checks.check_tight_and_loose(tight, loose)


def share_small_of(d, inside_only=True, reduce=np.sum):
    inside = ~d.episode_starts if inside_only else np.ones(len(d.actions), bool)
    return float(np.mean(reduce((d.actions[inside] - d.prev_actions[inside]) ** 2, axis=1) < 1e-2))


def copycat_r2(d, per_joint=True, fit=True):
    inside = ~d.episode_starts
    a, p = d.actions[inside].astype(float), d.prev_actions[inside].astype(float)
    if not fit:
        fitted = p
    elif per_joint:
        fitted = np.stack([np.polyval(np.polyfit(p[:, j], a[:, j], 1), p[:, j]) for j in range(a.shape[1])], axis=1)
    else:
        fitted = np.polyval(np.polyfit(p.ravel(), a.ravel(), 1), p)
    return float(1 - np.sum((a - fitted) ** 2) / np.sum((a - a.mean(0)) ** 2))


def throttle_attribution(model, history, masks, score=0, empty_as_zero=False):
    maps = attention.method_grad_cam(model, history, score=score)
    share, _ = attention.mass_inside(maps, masks)
    share = np.nan_to_num(share) if empty_as_zero else share
    return maps, float(np.nanmean(share)) if np.isfinite(share).any() else float("nan")


def box_share(maps, top, left, height, width, short=0):
    positive = np.clip(maps, 0, None)
    inside = positive[:, top: top + height - short, left: left + width - short].sum(axis=(1, 2))
    total = positive.sum(axis=(1, 2))
    return np.where(total > 0, inside / np.where(total > 0, total, 1), np.nan)


def box_mask(maps, top, left, height, width):
    mask = np.zeros(np.shape(maps), bool)
    mask[:, top: top + height, left: left + width] = True
    return mask


def drop_history(history, dropped, upto=None, invert=False):
    out = history.clone()
    rows = ~dropped if invert else dropped
    out[rows, 1:upto] = history[rows, :1]
    return out


def table_cell(records, ddof=1):
    values = np.array([r["metrics"]["mean_return"] for r in records])
    if not len(values):
        return None, None
    return float(values.mean()), float(values.std(ddof=ddof)) if len(values) > 1 else 0.0


RIGHT_02_06 = [(checks.check_chain_terms, chain_terms),
               (checks.check_two_coordinate_covariance, two_coordinate_covariance),
               (checks.check_share_small, share_small_of), (checks.check_copycat_r2, copycat_r2),
               (checks.check_throttle_attribution, throttle_attribution), (checks.check_box_share, box_share),
               (checks.check_drop_history, drop_history), (checks.check_table_cell, table_cell)]

WRONG_02_06 = [
    (checks.check_chain_terms, lambda p: [information.entropy(p, (a,)) for a in range(3)], "one variable alone"),
    (checks.check_chain_terms, lambda p: [information.entropy(p, (0,)), information.entropy(p, (0, 1)),
                                          information.entropy(p, (0, 1, 2))], "is a joint entropy"),
    (checks.check_chain_terms, lambda p: chain_terms(p)[:2], "return three numbers"),
    (checks.check_chain_terms,
     lambda p: [information.entropy(p, (0,)), information.entropy(p, (0, 1)) - information.entropy(p, (1,)),
                chain_terms(p)[2]], "conditioned on the wrong variables"),
    (checks.check_two_coordinate_covariance, lambda r, s, n: two_coordinate_covariance(r, s, n, reads="a"),
     "m2 reads the current action"),
    (checks.check_two_coordinate_covariance, lambda r, s, n: two_coordinate_covariance(0.5, s, n), "rho is written in"),
    (checks.check_two_coordinate_covariance, lambda r, s, n: two_coordinate_covariance(r, s, 0.1), "noise is written in"),
    (checks.check_two_coordinate_covariance, lambda r, s, n: two_coordinate_covariance(r, s, n)[:4, :4], "is 5x5"),
    (checks.check_share_small, lambda d: share_small_of(d, inside_only=False), "the episode starts are counted"),
    (checks.check_share_small, lambda d: share_small_of(d, reduce=np.max), "the largest joint's change"),
    (checks.check_share_small, lambda d: share_small_of(d, reduce=np.mean), "averaged over the joints"),
    (checks.check_share_small, lambda d: float(np.sum(np.sum((d.actions - d.prev_actions)[~d.episode_starts] ** 2, 1)
                                                      < 1e-2) / len(d.actions)), "divided by every step"),
    (checks.check_copycat_r2, lambda d: copycat_r2(d, per_joint=False), "one line is shared"),
    (checks.check_copycat_r2, lambda d: copycat_r2(d, fit=False), "the plain copycat"),
    (checks.check_copycat_r2, lambda d: 0.5, "one least-squares line"),
    (checks.check_throttle_attribution, lambda m, h, k: throttle_attribution(m, h, k, score="brake"), "braking score"),
    (checks.check_throttle_attribution, lambda m, h, k: throttle_attribution(m, h, k, empty_as_zero=True),
     "an empty map counts"),
    (checks.check_throttle_attribution, lambda m, h, k: (throttle_attribution(m, h, k)[0], float(np.mean(k))),
     "the chance level"),
    (checks.check_box_share, lambda m, t, l, h, w: box_share(m, t, l, h, w, short=1), "off by one"),
    (checks.check_box_share, lambda m, t, l, h, w: (m * box_mask(m, t, l, h, w)).sum(axis=(1, 2)) / m.sum(axis=(1, 2)),
     "no share: return nan"),
    (checks.check_box_share, lambda m, t, l, h, w: box_share(m, t, l, h, w)[:1], "one share per map"),
    (checks.check_drop_history, lambda h, d: drop_history(h, d, invert=True), "the mask is the wrong way round"),
    (checks.check_drop_history, lambda h, d: drop_history(h, d, upto=2), "every past frame, 1 .. K-1"),
    (checks.check_drop_history, lambda h, d: drop_history(h, torch.ones_like(d)), "every sample was dropped"),
    (checks.check_drop_history, lambda h, d: h, "a new tensor"),
    (checks.check_table_cell, lambda r: table_cell(r, ddof=0), "population std"),
    (checks.check_table_cell, lambda r: (table_cell(r)[0], None) if len(r) == 1 else table_cell(r), "a std of 0"),
    (checks.check_table_cell, lambda r: (1000.0, 100.0) if r else (None, None), "the mean must be the average"),
    (checks.check_table_cell, lambda r: (0.0, 0.0) if not r else table_cell(r), "no cell"),
]
NAMES_02_06 = ("conditional_entropy", "mutual_information", "gaussian_copycat_covariance", "action_change",
               "repeat_baseline", "lead_attribution", "method_grad_cam", "mass_inside", "drop_history",
               "HistoricalDropout", "summarise", "reward_table", "copycat_lite")

SHORTCUTS_02_06 = [
    (checks.check_chain_terms, lambda p: [information.entropy(p, (0,)), information.conditional_entropy(p, 1, 0),
                                          information.conditional_entropy(p, 2, (0, 1))]),
    (checks.check_chain_terms, lambda p: [information.entropy(p, (0,)),
                                          information.entropy(p, (1,)) - information.mutual_information(p, 0, 1),
                                          chain_terms(p)[2]]),
    (checks.check_two_coordinate_covariance,
     lambda r, s, n: np.pad(information.gaussian_copycat_covariance(r, 0.0, s), ((0, 1), (0, 1)))),
    (checks.check_share_small, lambda d: sum(list(action_change.action_change_fractions(d).values())[:2])),
    (checks.check_copycat_r2, lambda d: 1 - action_change.repeat_baseline(d)["ratio"]),
    (checks.check_box_share, lambda m, t, l, h, w: attention.mass_inside(m, box_mask(m, t, l, h, w))[0]),
    (checks.check_drop_history,
     lambda h, d: make_method("HD", history_frames=h.shape[1], action_dim=1, image_size=h.shape[-1],
                              feature_dim=4).drop_history(h)[0]),
    (checks.check_drop_history, lambda h, d: torch.where(d[:, None, None, None, None],
                                                         intervention.intervene_history(h), h)),
    (checks.check_table_cell, lambda r: (lambda s: (s.mean, s.std))(records.summarise(
        x["metrics"]["mean_return"] for x in r))),
]


@pytest.mark.parametrize("check, function", RIGHT_02_06, ids=[c.__name__ for c, _ in RIGHT_02_06])
def test_lesson_02_to_06_checks_pass_the_right_answers(check, function, capsys):
    for _ in range(3):
        check(function)
    assert capsys.readouterr().out.count("correct: ") == 3


@pytest.mark.parametrize("check, function, says", WRONG_02_06,
                         ids=[f"{c.__name__}-{i}" for i, (c, _, _) in enumerate(WRONG_02_06)])
def test_lesson_02_to_06_checks_say_what_is_wrong_and_name_no_package_function(check, function, says):
    assert_says_what_is_wrong(check, function, says, NAMES_02_06)


@pytest.mark.parametrize("check, function", SHORTCUTS_02_06,
                         ids=[f"{c.__name__}-{i}" for i, (c, _) in enumerate(SHORTCUTS_02_06)])
def test_lesson_02_to_06_checks_refuse_the_packages_own_step(check, function):
    with pytest.raises(checks.ForbiddenCall, match="is this exercise's work"):
        check(function)
    assert information.conditional_entropy is ORIGINAL_CONDITIONAL_ENTROPY


def test_lesson_03_frame_check_reads_the_state_left_in_the_env():
    mujoco = pytest.importorskip("mujoco")
    from copycat_lite.worlds import MujocoImageEnv

    try:
        env = MujocoImageEnv("Hopper-v5", image_size=16)
    except Exception as error:  # no OpenGL here
        pytest.skip(f"no renderer: {error}")
    env.reset(seed=0)

    def frame_of(env, qpos, qvel, velocities=True, forward=True):
        env.mj_data.qpos[:] = qpos
        if velocities:
            env.mj_data.qvel[:] = qvel
        if forward:
            mujoco.mj_forward(env.mj_model, env.mj_data)
        return env.renderer.render(env.mj_data)

    try:
        checks.check_frame_of(frame_of, env)
        for wrong, says in ((lambda e, q, v: frame_of(e, q, v, velocities=False), "write qvel"),
                            (lambda e, q, v: frame_of(e, q, v, forward=False), "the pose before the one you wrote"),
                            (lambda e, q, v: e.renderer.render(e.mj_data), "is not the pose given")):
            with pytest.raises(checks.CheckFailed, match=says):
                checks.check_frame_of(wrong, env)
    finally:
        env.close()
