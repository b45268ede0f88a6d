"""Every notebook pytest runs here (nbmake, student copies) runs unattended: no live widgets (copycat_lite/widgets.py)."""

import os

os.environ.setdefault("COPYCAT_NONINTERACTIVE", "1")
