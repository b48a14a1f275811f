"""Where the project writes on the user's behalf: the user data folder.

``$RSG_HOME`` when set, else ``$XDG_DATA_HOME/rsg``, else ``~/.local/share/rsg``. The shipped
library and classifier inside the installed package are only read.
"""

from __future__ import annotations

import os
from pathlib import Path


def user_home() -> Path:
    """The user data folder (module docstring); not created here."""
    if os.environ.get("RSG_HOME"):
        return Path(os.environ["RSG_HOME"]).expanduser()
    data = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(data) / "rsg"
