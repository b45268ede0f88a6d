"""Demonstrations, from collection to training batches.

* :mod:`.demonstrations` - the container (:class:`Demonstrations`), its histories and splits;
* :mod:`.storage` - the two disk formats (``.npz``, memory-mapped ``.demos`` folders), the
  row-by-row writer and its lock;
* :mod:`.batches` - :class:`Batch`, :class:`HistoryBatches` and :func:`frames_to_history`, the
  one uint8-frames-to-float-histories conversion;
* :mod:`.collect` - collection (toy world, MuJoCo-Image) and the per-preset caches.
"""

from .batches import Batch, HistoryBatches, frames_to_history
from .demonstrations import DemonstrationFileError, Demonstrations, concatenate_demonstrations, with_previous_actions
from .storage import (
    FORMAT_VERSION,
    DemonstrationWriter,
    config_hash,
    load_demonstrations,
    save_demonstrations,
)

__all__ = [
    "Batch", "HistoryBatches", "frames_to_history", "DemonstrationFileError", "Demonstrations",
    "concatenate_demonstrations", "with_previous_actions", "FORMAT_VERSION", "DemonstrationWriter", "config_hash",
    "load_demonstrations", "save_demonstrations",
]
