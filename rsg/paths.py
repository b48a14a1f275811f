"""Where the project reads and writes on the user's behalf.

The user data folder is ``$RSG_HOME`` when set, else ``$XDG_DATA_HOME/rsg``, else
``~/.local/share/rsg``. The skill library and the terrain classifier shipped inside the
package are only read: a command that changes a library (a build, new contexts, a retrained
graph) without an explicit ``--path`` works on the user's library, ``<home>/library``, made
as a copy of the shipped one the first time; ``rsg train perception`` writes
``<home>/terrain_classifier.npz``. Reading prefers the user's copy where there is one.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

SHIPPED_LIBRARY = Path(__file__).parent / "data" / "library"
SHIPPED_CLASSIFIER = Path(__file__).parents[1] / "perception" / "data" / "terrain_classifier.npz"
MANIFEST = "manifest.json"  # a folder holding one is a library


def user_home() -> Path:
    """The user data folder (module docstring); not created here."""
    if os.environ.get("RSG_HOME"):
        return Path(os.environ["RSG_HOME"]).expanduser()
    data = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(data) / "rsg"


def user_library() -> Path:
    return user_home() / "library"


def library_to_read() -> Path:
    """The user's library when there is one, else the shipped library."""
    return user_library() if (user_library() / MANIFEST).is_file() else SHIPPED_LIBRARY


def library_to_write() -> Path:
    """The user's library, copied from the shipped one first when there is none (the copy
    is made beside it and renamed into place, so a half copy never looks like a library)."""
    target = user_library()
    if not (target / MANIFEST).is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".library.", dir=target.parent))
        shutil.copytree(SHIPPED_LIBRARY, staging, dirs_exist_ok=True)
        if target.exists() and any(target.iterdir()):
            shutil.rmtree(staging)
            raise FileExistsError(f"{target} holds files but no skill library: move it away, "
                                  "or name a library with --path")
        if target.exists():
            target.rmdir()
        staging.rename(target)
    return target


def user_classifier() -> Path:
    return user_home() / "terrain_classifier.npz"


def classifier_to_read() -> Path:
    """The user's retrained terrain classifier when there is one, else the shipped one."""
    return user_classifier() if user_classifier().is_file() else SHIPPED_CLASSIFIER
