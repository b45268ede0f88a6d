"""Make the README's figure, ``docs/figures/toy_world.png``, from code and the committed records.

What it draws (the first figure of lesson 01, and the outcomes lesson 01 reads from the records):

* top row: what a toy-world policy sees, at six moments of one expert episode (the `lite` preset's
  frame size, environment seed 3, as lesson 01 section 1 draws it): following the lead car, the lead
  car stopped, the lead car turning off, a red light, green again, the free road. A frame shows the
  gap but not the speeds, so a policy needs a history of frames, and a history shows its own previous
  action;
* bottom: each of the seven methods' recorded outcomes in the toy world (``data/results/lite/toy/``,
  every recorded seed: the share of evaluation episodes that succeed, collide with the lead car, run
  a red light or time out, mean over seeds).

Run from the repository root (a few seconds): ``python docs/make_figures.py``. The PNG is
committed; re-run this after the toy records change.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt
import numpy as np

from copycat_lite import get_preset
from copycat_lite.experiments.worlds import TOY, method_order
from copycat_lite.methods import METHODS, is_oracle
from copycat_lite.records import load_records, summary_table
from copycat_lite.worlds import CopycatDrivingEnv, ToyExpert

FIGURE = Path(__file__).resolve().parent / "figures" / "toy_world.png"
RECORDS = "lite"
OUTCOMES = (("success_rate", "success", "tab:green"), ("collision_rate", "collision", "tab:red"),
            ("red_light_rate", "ran a red light", "tab:orange"), ("timeout_rate", "timeout (stuck)", "tab:grey"))


def expert_moments(image_size: int, seed: int = 3) -> tuple[list, list, dict[str, int]]:
    """One expert episode's frames and infos, and the six moments lesson 01 shows (its own rule)."""
    env = CopycatDrivingEnv(image_size=image_size, traffic="regular")
    obs, info = env.reset(seed=seed)
    expert = ToyExpert(env)
    frames, infos = [obs], [info]
    while True:
        obs, _, terminated, truncated, info = env.step(expert())
        frames.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    gaps = np.array([i["gap"] for i in infos])
    red = np.array([i["red_light"] for i in infos])
    lead_speed = np.array([i["lead_speed"] for i in infos])
    moments = {"following": 40, "lead car stopped": int(np.argmin(np.where(gaps < 100, lead_speed, 9))),
               "lead car turns off": int(np.argmax(gaps >= 100)) - 3, "red light": int(np.argmax(red > 0)) + 15,
               "green again": int(len(red) - 1 - np.argmax(red[::-1] > 0)) + 2, "free road": len(frames) - 10}
    return frames, infos, moments


def main() -> int:
    image_size = get_preset("lite").toy.image_size
    frames, infos, moments = expert_moments(image_size)
    records = [r for r in load_records(RECORDS, TOY) if r["method"] in METHODS]
    if not records:
        print(f"no toy records in {RECORDS}: run `python -m copycat_lite sweep --worlds toy --preset {RECORDS}`",
              file=sys.stderr)
        return 2
    table = summary_table(records, [key for key, _, _ in OUTCOMES])
    methods = sorted(table, key=method_order)
    seeds = max(table[m]["success_rate"].n for m in methods)

    fig = plt.figure(figsize=(10.4, 4.8), dpi=80)
    grid = fig.add_gridspec(2, len(moments), height_ratios=(1.0, 1.25), hspace=0.55, wspace=0.08)
    for k, (label, t) in enumerate(moments.items()):
        ax = fig.add_subplot(grid[0, k])
        ax.imshow(frames[t], interpolation="nearest")
        ax.set_xticks([]), ax.set_yticks([])
        ax.set_title(f"{label}\nt={t}, v={infos[t]['speed']:.2f} m/step", fontsize=7)
    fig.text(0.5, 0.99, f"What a policy sees ({image_size} × {image_size} px) at six moments of one expert episode: "
             "the gap shows, the speeds do not", ha="center", va="top", fontsize=10)

    ax = fig.add_subplot(grid[1, :])
    x = np.arange(len(methods))
    bottom = np.zeros(len(methods))
    for key, label, colour in OUTCOMES:
        share = np.array([100 * table[m][key].mean if table[m][key].n else 0.0 for m in methods])
        ax.bar(x, share, 0.6, bottom=bottom, label=label, color=colour)
        bottom += share
    ax.set_xticks(x, [f"{m} (oracle)" if is_oracle(m) else m for m in methods])
    ax.set(ylabel="episodes (%)", ylim=(0, 100),
           title=f"Recorded outcomes of the seven methods ({RECORDS} preset, mean over {seeds} seeds); "
                 "BCSO sees one frame, the others a history")
    ax.title.set_fontsize(10)
    ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=80, bbox_inches="tight")
    print(f"wrote {FIGURE.relative_to(Path.cwd()) if FIGURE.is_relative_to(Path.cwd()) else FIGURE} "
          f"({FIGURE.stat().st_size // 1024} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
