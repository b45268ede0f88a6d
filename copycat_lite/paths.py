"""Where the project's files live, independent of the working directory.

Notebooks run with their own folder as the working directory (nbmake does this),
so every path is resolved from the package's location, never from ``os.getcwd()``.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent
DATA_DIR = REPO_ROOT / "data"
RESULTS_DIR = DATA_DIR / "results"
REPRODUCTIONS_DIR = DATA_DIR / "reproductions"  # `reproduce --save`: records re-made elsewhere, beside their own


def repo_relative(path: Path) -> str:
    """``path`` as a command typed at the repository's root names it (absolute if it lies outside)."""
    resolved = Path(path).resolve()
    return str(resolved.relative_to(REPO_ROOT)) if resolved.is_relative_to(REPO_ROOT) else str(path)


def cache_dir() -> Path:
    """The git-ignored cache of expensive artefacts (``$COPYCAT_CACHE`` or ``<repo>/.cache``)."""
    path = Path(os.environ.get("COPYCAT_CACHE", REPO_ROOT / ".cache"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def checkpoint_path(preset: str, world: str, method: str, seed: int) -> Path:
    """Where a run's training state is kept until its record is written (git-ignored cache)."""
    return cache_dir() / "checkpoints" / preset / world / method / f"seed{seed}.ckpt"


def model_path(preset: str, world: str, method: str, seed: int) -> Path:
    """Where a run's trained weights are kept for the analyses (git-ignored cache, not committed)."""
    return cache_dir() / "models" / preset / world / method / f"seed{seed}.pt"
