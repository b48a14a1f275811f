"""Changing a library and its graph together, atomically: ``edit_library`` and ``forget``.

A skill lives in two files that must agree (the library's manifest and ``graph/graph.json``:
a graph is only loaded for the library it was trained on), so one write after the other
would leave, if interrupted, a library no command can load. An edit therefore works on a
staging copy beside the library (skill and weight files hard-linked: every write in the
project replaces a file by rename, so a link is never changed in place), and the copy is
swapped in with one ``renameat2(RENAME_EXCHANGE)`` (Linux). Where the kernel offers no
exchange, the swap is two renames, with the previous library kept as ``<name>.old`` until
the second has run. An edit holds ``.<name>.lock`` beside the library (``flock``), so two
processes never write the same files, and reads the library afresh under it.

The shipped library is never edited, and ``forget`` removes only grown skills: the shipped
ones are what the graph was trained on, and the agent's recoveries and fallbacks name them
(``rsg library build --rebuild`` is the way to change those).
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rsg.graph.trained import TrainedGraph
from rsg.paths import MANIFEST, SHIPPED_LIBRARY
from rsg.skills.library import SkillLibrary

RENAME_EXCHANGE = 2
AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> None:
    """Swap two folders' names in one step (``renameat2``), or in two renames where the
    kernel cannot (module docstring)."""
    libc = ctypes.CDLL(None, use_errno=True)
    swap = getattr(libc, "renameat2", None)
    if swap is not None and swap(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b),
                                 RENAME_EXCHANGE) == 0:
        return
    old = b.with_name(b.name + ".old")
    b.rename(old)
    a.rename(b)
    old.rename(a)


def _linked_copy(source: Path, target: Path) -> None:
    """``source``'s files under ``target``: hard links where the file system allows."""
    def link(src: str, dst: str) -> None:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    shutil.copytree(source, target, copy_function=link, dirs_exist_ok=True)


def _refuse_shipped(root: Path) -> None:
    if root.resolve() == SHIPPED_LIBRARY.resolve():
        raise ValueError(f"{root} is the library shipped with the package, which is only "
                         "read; work on the user's library (leave out --path)")


@contextmanager
def edit_library(root: Path) -> Iterator[tuple[SkillLibrary, TrainedGraph]]:
    """The library at ``root`` and its graph, to change; what is saved to them inside the
    ``with`` replaces the library in one step when the block ends without an error, and is
    dropped otherwise."""
    from rsg.graph.cli import load_graph

    root = Path(root)
    _refuse_shipped(root)
    if not (root / MANIFEST).is_file():
        raise ValueError(f"no skill library in {root}")
    with open(root.parent / f".{root.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
        try:
            _linked_copy(root, staging)
            yield SkillLibrary(staging), load_graph(staging)
            _exchange(staging, root)
        finally:
            shutil.rmtree(staging, ignore_errors=True)  # after the swap: the old library


def forget(root: Path, skill_id: str) -> None:
    """Remove one grown skill from the library at ``root`` and from its graph, in one step;
    refused for an unknown id, a skill the package ships, and a part of another skill."""
    with edit_library(root) as (library, graph):
        if skill_id not in library.ids:
            raise ValueError(f"no skill {skill_id!r} in {root} (`rsg library info` lists "
                             "them)")
        if skill_id in SkillLibrary(SHIPPED_LIBRARY).ids:
            raise ValueError(f"{skill_id!r} ships with the package: only grown skills are "
                             "forgotten (rebuild a shipped one with `rsg library build "
                             "--rebuild`)")
        users = [r.meta.id for r in library.manifest.skills if skill_id in r.meta.parts]
        if users:
            raise ValueError(f"{skill_id!r} is a part of {', '.join(users)}: forget those "
                             "first")
        graph.remove(skill_id)
        library.remove([skill_id])
        graph.save(library.root)
