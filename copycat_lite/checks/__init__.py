"""The lessons' exercise checks: they test the student's code, not the package's.

A check cell after an exercise calls one ``check_*`` function with the student's function
(``from copycat_lite import checks``; ``checks.check_stack(my_stack, namespace=globals())``).
The shared machinery (hidden references, random cases, the package's step switched off,
the failure messages) is :mod:`copycat_lite.checks.machinery`; each lesson's checks are a
module of their own: :mod:`~copycat_lite.checks.lesson01`, :mod:`~copycat_lite.checks.lesson02`, ...,
:mod:`~copycat_lite.checks.lesson07`. Everything is re-exported here.
"""

from __future__ import annotations

from . import lesson01, lesson02, lesson03, lesson04, lesson05, lesson06, lesson07, machinery
from .lesson01 import (
                       check_copycat_mse,
                       check_intervention,
                       check_ours_forward,
                       check_ours_loss,
                       check_residual_target,
                       check_stack,
)
from .lesson02 import check_chain_terms, check_tight_and_loose, check_two_coordinate_covariance
from .lesson03 import check_copycat_r2, check_frame_of, check_share_small
from .lesson04 import check_adam_runs, check_drop_history, check_table_cell
from .lesson05 import check_change_rates, check_leak_previous_action, check_still_past
from .lesson06 import check_box_share, check_throttle_attribution, check_untrained_attribution
from .lesson07 import (
                       check_branch_targets,
                       check_streams_without_stop_gradient,
                       check_verdict,
)
from .machinery import (
                       CheckFailed,
                       ForbiddenCall,
                       expect,
                       fail,
                       forbidden,
                       history_shapes,
                       new_rng,
                       passed,
                       random_actions,
                       random_frames,
                       seeded,
                       sizes,
)

__all__ = [
                       "CheckFailed",
                       "ForbiddenCall",
                       "check_adam_runs",
                       "check_box_share",
                       "check_branch_targets",
                       "check_chain_terms",
                       "check_change_rates",
                       "check_copycat_mse",
                       "check_copycat_r2",
                       "check_drop_history",
                       "check_frame_of",
                       "check_intervention",
                       "check_leak_previous_action",
                       "check_ours_forward",
                       "check_ours_loss",
                       "check_residual_target",
                       "check_share_small",
                       "check_stack",
                       "check_still_past",
                       "check_streams_without_stop_gradient",
                       "check_table_cell",
                       "check_throttle_attribution",
                       "check_tight_and_loose",
                       "check_two_coordinate_covariance",
                       "check_untrained_attribution",
                       "check_verdict",
                       "expect",
                       "fail",
                       "forbidden",
                       "history_shapes",
                       "lesson01",
                       "lesson02",
                       "lesson03",
                       "lesson04",
                       "lesson05",
                       "lesson06",
                       "lesson07",
                       "machinery",
                       "new_rng",
                       "passed",
                       "random_actions",
                       "random_frames",
                       "seeded",
                       "sizes",
]
