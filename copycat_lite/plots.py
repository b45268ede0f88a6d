"""Charts the lessons share. They draw rows that the reports return; they compute nothing themselves.

:func:`verdict_chart` is the one picture of the paper's ordering claims: a forest plot, one
panel per world (a task's returns, or a toy world's success rate, have their own scale), one row
per claim, each difference of means with its interval of two standard errors, the side of zero the
paper's claim lies on shaded, and each verdict in its colour. It reads
:func:`copycat_lite.reports.claim_verdicts`, :func:`~copycat_lite.reports.ablation_verdicts` and
:func:`~copycat_lite.reports.ordering_chart_rows` rows.
"""

from __future__ import annotations

from typing import Sequence

VERDICT_COLOURS = {"yes": "tab:green", "no": "tab:red", "unclear": "tab:grey", "n/a": "lightgrey"}
VERDICT_LABELS = {"yes": "holds (beyond 2 SE, the paper's side)", "no": "reversed (beyond 2 SE, the other side)",
                  "unclear": "unclear (within 2 SE)", "n/a": "too few seeds for a verdict"}


def verdict_chart(rows: Sequence[dict], title: str = "The paper's claims, checked", world: str | None = None,
                  standard_errors: float = 2.0, scale: dict[str, float] | None = None, unit: str = "",
                  panel_width: float = 3.6, columns: int | None = None):
    """A forest plot of claim rows; returns the matplotlib figure.

    ``rows``: dicts with ``claim``, ``diff``, ``se``, ``verdict`` and ``paper_diff`` (the paper's
    a − b, or None where the paper gives no number: its claim's sign is then "a > b"), and ``task``
    for the panel (``world`` names the panel of rows without one, e.g. the ablations' world).
    ``scale``: a factor per panel (100 for success rates in %); ``unit``: the x-axis's unit.
    A claim without a difference (no records, or one seed) is listed at the panel's centre, hollow.
    ``columns``: panels per row of the figure (default: all in one row); the rows share the claims.
    """
    import matplotlib.pyplot as plt

    panels = list(dict.fromkeys(r.get("task") or world or "" for r in rows))
    claims = list(dict.fromkeys(r["claim"] for r in rows))
    ncols = min(columns or len(panels), len(panels)) or 1
    nrows = -(-max(len(panels), 1) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_width * ncols + 3.2, nrows * (0.42 * len(claims) + 1.6)),
                             squeeze=False, sharey=True)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    for ax, panel in zip(axes.ravel(), panels):
        factor = (scale or {}).get(panel, 1.0)
        found = {r["claim"]: r for r in rows if (r.get("task") or world or "") == panel}
        reach = max([abs(r["diff"]) + standard_errors * r["se"] for r in found.values() if r["diff"] is not None]
                    or [1.0]) * factor * 1.1
        for y, claim in enumerate(claims):
            r = found.get(claim)
            if r is None:
                continue
            side = -1.0 if r["paper_diff"] is not None and r["paper_diff"] < 0 else 1.0
            ax.axhspan(y - 0.45, y + 0.45, xmin=0.5 if side > 0 else 0.0, xmax=1.0 if side > 0 else 0.5,
                       color="tab:green", alpha=0.1, lw=0)
            colour = VERDICT_COLOURS.get(r["verdict"], "black")
            if r["diff"] is None:
                ax.plot(0, y, "o", mfc="none", mec=colour, ms=6)
                continue
            ax.errorbar(r["diff"] * factor, y, xerr=standard_errors * r["se"] * factor, fmt="o", color=colour,
                        ecolor=colour, capsize=3, ms=6, mfc=colour if r["verdict"] != "n/a" else "none")
        ax.axvline(0, color="black", lw=0.8)
        ax.set_xlim(-reach, reach)
        ax.set_title(panel or "")
        ax.set_xlabel(f"a − b{f' ({unit})' if unit else ''}, ± {standard_errors:g} SE")
    axes[0][0].set_yticks(range(len(claims)), claims)
    for row in axes:
        row[0].tick_params(axis="y", labelsize=8)
    axes[0][0].set_ylim(len(claims) - 0.5, -0.5)
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=VERDICT_LABELS[v])
               for v, c in VERDICT_COLOURS.items() if any(r["verdict"] == v for r in rows)]
    handles.append(plt.Rectangle((0, 0), 1, 1, color="tab:green", alpha=0.15, label="the paper's side"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.08 / nrows, 1, 1))
    return fig


METHOD_COLOURS = {"BCSO": "tab:grey", "BCOH": "tab:red", "OURS": "tab:blue"}


def knob_chart(rows: Sequence[dict], knob: str, label: str | None = None,
               panels=(("success", "success (%)"), ("missed", "crossing restarts missed (%)"))):
    """The copycat knob: per method, each panel's metric (mean ± std over seeds, %) against the knob's value.

    ``rows``: :func:`copycat_lite.reports.knob_rows` rows. The x axis is logarithmic (the values
    double). Returns the matplotlib figure.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.4), squeeze=False)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for ax, (key, title) in zip(axes[0], panels):
        for method in methods:
            mine = sorted((r for r in rows if r["method"] == method and r[key] is not None), key=lambda r: r["value"])
            if not mine:
                continue
            x = [r["value"] for r in mine]
            y = [100 * r[key] for r in mine]
            err = [100 * (r[f"{key}_std"] or 0.0) for r in mine]
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=method, color=METHOD_COLOURS.get(method))
        ax.set_xscale("log")
        ax.set_xticks(sorted({r["value"] for r in rows}))
        ax.set_xticklabels([f"{v:g}" for v in sorted({r["value"] for r in rows})])
        ax.minorticks_off()
        ax.set_xlabel(label or knob)
        ax.set_title(title, fontsize=10)
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return fig
