"""``python -m copycat_lite <command>``: see :mod:`copycat_lite.cli`."""

from .cli import main

raise SystemExit(main())
