"""Reports, the top floor: tables, verdicts, training sets, costs and early-stop replays, read from records.

They read records (``data/results/``), never runs, and return data (rows as dicts, or a
markdown table); notebooks format them. Nothing on the write side (the runner, the analyses,
the executors) imports this package (``tests/test_layout.py``).

* :mod:`.tables` - Table 3 / Table 10 beside the paper's, the toy world's tables, Table 4 and
  the analysis tables, the variants, the learning curves, the ablations' rows;
* :mod:`.verdicts` - the paper's claims (data: ``data/paper/claims.json``) checked at two
  standard errors, Table 4's orderings, the runs that read no history;
* :mod:`.training_sets` - which demonstrations each record trained on;
* :mod:`.costs` - where each run's time went, and a grid's core-hours;
* :mod:`.stopping` - did a run stop by its own early stopping, and replays of other rules;
* :mod:`.recipes` - the OURS - BCOH offline gap of each recorded variant, and the pre-registered rule that
  chooses a recipe on it (``data/results/lite/mujoco-design.md``).
* :mod:`.knob` - the copycat knob: one world parameter swept, per method (``toy-copycat-design.md``);
* :mod:`.reproductions` - the kept reproductions: records re-made on another CPU or in another precision;
* :mod:`.findings` - every claim on every world it is checked on, in three words (reproduced, reversed, not
  shown): the README's findings table (``python -m copycat_lite.reports.findings --write README.md``).
"""

from ..paper import PAPER_METHODS
from ..records import analysis_world
from .costs import (ABLATION_COST_LIKE, COST_PARTS, ablation_cost, cost_rows, format_lesson_time, format_lesson_times, format_reproduce_cost,
                    format_toy_grid_times, grid_cost, read_lesson_times, read_toy_grid_times, read_train_speed, reproduce_cost)
from .knob import (
                   CROSSING_COLUMNS,
                   CROSSING_LABELS,
                   KNOB_METRICS,
                   crossing_table,
                   format_knob_rows,
                   knob_ordering,
                   knob_rows,
                   knob_world,
)
from .reproductions import format_reproductions, load_reproductions, reproduction_rows
from .recipes import (ADMISSIBLE_WORSENING, PRESET_LABEL, REFERENCE_METHOD, choose_recipe, diagnosis_rows,
                      format_choice, format_diagnosis, measure_residual_baselines, read_residual_baselines,
                      recipe_gaps)
from .stopping import (
                     convergence_rows,
                     early_stopped_records,
                     replay_early_stop,
                     tolerance_rows,
)
from .tables import (
                     ABLATION_REFERENCES,
                     ANALYSIS_COLUMNS,
                     ANALYSIS_LABELS,
                     ATTENTION_COLUMNS,
                     CONDITION_LABELS,
                     MUJOCO_METHODS,
                     PAPER_TASK_NAMES,
                     TABLE10_METHODS,
                     TOY_COLUMNS,
                     TOY_LABELS,
                     TOY_TRAFFICS,
                     ablation_rows,
                     analysis_table,
                     condition_key,
                     format_reward_table,
                     format_variant_rows,
                     learning_curve_rows,
                     paper_rewards,
                     paper_table4,
                     record_tasks,
                     return_digits,
                     reward_table,
                     reward_table_of,
                     table4_markdown,
                     task_digits,
                     toy_conditions_rows,
                     toy_conditions_table,
                     toy_table,
                     variant_rows,
)
from .training_sets import (
                     DIGEST_KEYS,
                     collection_match,
                     demonstration_sets,
                     
                     format_demonstration_sets,
                     paired_seeds,
                     record_digest,
                     rerun_pairs,
                     training_set,
)
from .verdicts import (
                     ABLATION_CLAIMS,
                     MIN_VERDICT_SEEDS,
                     TABLE3_CLAIMS,
                     TABLE10_CLAIMS,
                     ablation_task,
                     ablation_verdicts,
                     claim_pair,
                     claim_verdicts,
                     
                     format_verdicts,
                     history_blind_runs,
                     ordering_chart_rows,
                     ordering_verdicts,
                     paper_claims,
                     record_verdicts,
                     two_sample_verdict,
                     verdict_counts, ORDERING_MEASURES,
)

__all__ = [
    "CROSSING_COLUMNS", "CROSSING_LABELS", "KNOB_METRICS", "crossing_table", "format_knob_rows", "knob_ordering",
    "knob_rows", "knob_world",
    "ADMISSIBLE_WORSENING", "PRESET_LABEL", "REFERENCE_METHOD", "choose_recipe", "diagnosis_rows", "format_choice",
    "format_diagnosis", "measure_residual_baselines", "read_residual_baselines", "recipe_gaps",
    "ABLATION_CLAIMS", "ABLATION_COST_LIKE", "ABLATION_REFERENCES", "ANALYSIS_COLUMNS", "ANALYSIS_LABELS",
    "ATTENTION_COLUMNS", "CONDITION_LABELS", "COST_PARTS", "DIGEST_KEYS", "MIN_VERDICT_SEEDS", "MUJOCO_METHODS",
    "PAPER_METHODS", "PAPER_TASK_NAMES", "TABLE10_CLAIMS", "TABLE10_METHODS", "TABLE3_CLAIMS", "TOY_COLUMNS",
    "TOY_LABELS", "TOY_TRAFFICS", "ablation_cost", "ablation_rows", "ablation_task", "ablation_verdicts",
    "analysis_table", "analysis_world", "claim_pair", "claim_verdicts", "collection_match", "condition_key",
    "convergence_rows", "cost_rows", "demonstration_sets", "early_stopped_records", 
    "format_demonstration_sets", "format_reward_table", "format_variant_rows",
    "format_verdicts", "grid_cost", "reproduce_cost", "format_reproduce_cost", "history_blind_runs", "learning_curve_rows", "ordering_chart_rows",
    "ordering_verdicts", "paired_seeds",
    "paper_claims", "paper_rewards", "paper_table4", "record_digest", "record_tasks", "replay_early_stop",
    "rerun_pairs", "return_digits", "reward_table", "reward_table_of", "table4_markdown", "task_digits",
    "tolerance_rows", "toy_conditions_rows", "toy_conditions_table", "toy_table", "training_set",
    "record_verdicts", "two_sample_verdict", "variant_rows", "verdict_counts", "ORDERING_MEASURES",
    "findings_rows", "format_findings_table",
]


def __getattr__(name: str):
    # findings.py is also a command (python -m copycat_lite.reports.findings --write README.md): imported here
    # eagerly, runpy would find it imported before running it and warn; so its two names load on first use
    if name in ("findings_rows", "format_findings_table"):
        from . import findings

        return getattr(findings, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
