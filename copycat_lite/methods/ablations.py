"""The paper's ablations (Table 5 and its appendix) as methods, by name (lesson 7).

Each variant is one of the seven methods' classes with an option, or a class of its own
(:mod:`~copycat_lite.methods.memory_only`, :mod:`~copycat_lite.methods.two_stream`), so the
runner, the records, the intervention and the probes treat it as any method:
``python -m copycat_lite sweep --worlds toy --methods OURS-no-stop-gradient``.
``paper_row`` names its row in ``data/paper/tables.json`` (``ablations``).

The opt-in settings ``memory_final_relu`` and ``velocity_weight`` (``methods/base.py``, ``ours.py``)
reach every ablation as they reach OURS: every variant here has a memory stream (OURS's five
variants, both memory-only controllers, and the two-stream networks' second encoder, OURS's
memory encoder trained by the action loss), so ``memory_final_relu=False`` ends each memory
encoder in its linear layer, and ``velocity_weight`` puts a velocity head on each stream.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import Method
from .memory_only import MemoryOnly
from .ours import ResidualActionPrediction
from .two_stream import TwoStreamBCOH, TwoStreamKeyframe


@dataclass(frozen=True)
class Ablation:
    cls: type[Method]
    options: dict = field(default_factory=dict)
    paper_row: str = ""
    changes: str = ""  # what differs from OURS, in one line

    def build(self, name: str, **sizes) -> Method:
        model = self.cls(**sizes, **self.options)
        model.name = name  # records, checkpoints and tables know it by its variant name
        return model


ABLATIONS: dict[str, Ablation] = {
    "Memory-only-residual": Ablation(
        MemoryOnly, {"controller": "residual"}, "Memory only: residual controller",
        "no policy stream: act a_{t-1} + r_t from the memory stream's residual"),
    "Memory-only-learned": Ablation(
        MemoryOnly, {"controller": "learned"}, "Memory only: learned controller",
        "no policy stream: a head on sg(m_t) alone predicts a_t"),
    "OURS-target-action": Ablation(
        ResidualActionPrediction, {"memory_target": "action"}, "Memory module objective: a_t",
        "the memory stream predicts a_t instead of a_t - a_{t-1}"),
    "OURS-target-previous-action": Ablation(
        ResidualActionPrediction, {"memory_target": "previous_action"}, "Memory module objective: a_{t-1}",
        "the memory stream predicts a_{t-1} instead of a_t - a_{t-1}"),
    "OURS-no-stop-gradient": Ablation(
        ResidualActionPrediction, {"stop_gradient": False}, "Without stop-gradient layer",
        "the policy head reads m_t itself: the action loss trains the memory stream too"),
    "OURS-2-branches": Ablation(
        ResidualActionPrediction, {"residual_branches": 2}, "2 residual branches",
        "two heads on m_t: a_t - a_{t-1} and a_t - a_{t-2}"),
    "OURS-4-branches": Ablation(
        ResidualActionPrediction, {"residual_branches": 4}, "4 residual branches",
        "four heads on m_t: a_t - a_{t-i}, i = 1..4"),
    "BCOH-two-stream": Ablation(
        TwoStreamBCOH, {}, "Two-streams BCOH",
        "both streams read the history, no residual loss, no stop-gradient, BCOH's loss"),
    "Keyframe-two-stream": Ablation(
        TwoStreamKeyframe, {}, "Two-streams Keyframe",
        "both streams read the history, no residual loss, no stop-gradient, Keyframe's weighted loss"),
}
