"""The lessons' shared charts draw what the reports return."""

import matplotlib

matplotlib.use("Agg")

from copycat_lite import plots  # noqa: E402
from copycat_lite.plots import verdict_chart  # noqa: E402


def _row(claim, task, diff, se, verdict, paper_diff=None):
    return {"claim": claim, "task": task, "diff": diff, "se": se, "verdict": verdict, "paper_diff": paper_diff}


def test_the_verdict_chart_has_a_panel_per_world_and_a_row_per_claim():
    rows = [_row("a > b", "Hopper-v5", 50.0, 10.0, "yes"), _row("c > d", "Hopper-v5", -40.0, 10.0, "no"),
            _row("a > b", "Ant-v5", 1.0, 5.0, "unclear", paper_diff=-3.0), _row("c > d", "Ant-v5", None, None, "n/a")]
    fig = verdict_chart(rows, "test")
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == ["Hopper-v5", "Ant-v5"]
    assert [t.get_text() for t in axes[0].get_yticklabels()] == ["a > b", "c > d"]
    hopper = axes[0]
    assert hopper.get_xlim()[1] >= 70  # the widest interval fits: 50 + 2 x 10
    shaded = [p for p in axes[1].patches]  # the paper's side of each claim: its sign flips with paper_diff < 0
    assert len(shaded) == 2 and shaded[0].get_x() < shaded[1].get_x() + 1e-9
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(legend) == 5 and legend[-1] == "the paper's side"


def test_rows_without_a_task_go_to_the_named_world_and_scale_applies():
    rows = [_row("x > y", None, 0.3, 0.1, "yes")]
    fig = verdict_chart(rows, "ablations", world="toy", scale={"toy": 100}, unit="success %")
    (ax,) = fig.axes
    assert ax.get_title() == "toy" and "success %" in ax.get_xlabel()
    assert ax.get_xlim()[1] >= 50  # (0.3 + 2 x 0.1) x 100


def test_the_verdict_chart_wraps_its_panels_into_rows_of_columns():
    # lesson 5: one panel per world and measure, the measures one row each
    rows = [_row(c, f"{w}\n{m}", 1.0, 0.2, "yes", paper_diff=-1.0 if m == "change" else 1.0)
            for m in ("change", "probe") for w in ("toy", "Hopper-v5", "Walker2d-v5") for c in ("a > b", "c > d")]
    fig = verdict_chart(rows, "test", columns=2)
    axes = fig.axes
    assert len(axes) == 6 and [ax.get_visible() for ax in axes] == [True] * 6
    assert [ax.get_title() for ax in axes][:3] == ["toy\nchange", "Hopper-v5\nchange", "Walker2d-v5\nchange"]
    assert fig.get_size_inches()[1] > verdict_chart(rows[:2], "one row").get_size_inches()[1] * 2.5
    three = verdict_chart(rows[:6], "three panels in two columns", columns=2)
    assert [ax.get_visible() for ax in three.axes] == [True, True, True, False]
    left = three.axes[0].patches[0]  # change: the paper's side is left of zero
    assert left.get_x() + left.get_width() <= 0.5 + 1e-9


def test_the_knob_chart_has_a_line_per_method_on_a_log_axis():
    rows = [{"value": v, "method": m, "success": s, "success_std": 0.1, "missed": 1 - s, "missed_std": None}
            for v, s in ((0.075, 0.1), (0.15, 0.4), (0.3, 0.9)) for m in ("BCOH", "OURS")]
    fig = plots.knob_chart(rows, "pedestrian_speed", label="pedestrians' pace (m/step)")
    success, missed = fig.axes
    assert success.get_xscale() == "log" and len(success.lines) >= 2
    assert [t.get_text() for t in success.get_legend().get_texts()] == ["BCOH", "OURS"]
    assert success.get_xlabel() == "pedestrians' pace (m/step)"
    assert "missed" in missed.get_title()
