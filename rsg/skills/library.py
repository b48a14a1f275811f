"""A skill library on disk: ``manifest.json`` (pydantic-validated) and one ``.npz`` per skill.

    library/
      manifest.json        {"version": 1, "skills": [SkillRecord, ...]}
      skills/<id>-<sha>.npz  the skill's tensors (no pickle: loaded with allow_pickle=False)

Every file is written atomically (temporary file, then rename) and the manifest only after
the skill's file, so an interrupted build leaves a valid library of the skills finished so
far (which is what lets a build resume). A skill's file is named by its content's hash
(``skills/<id>-<sha>.npz``), so replacing a skill never overwrites the file the manifest
still lists; the old file goes after the new manifest. Each record carries the SHA-256 of its
file, checked on load.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Collection, Iterable
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from rsg.paths import MANIFEST
from rsg.skills.meta import SkillMeta
from sim.files import atomic_path

if TYPE_CHECKING:  # torch and the skills' modules load where a skill is (torch: a library's
    # manifest and arrays are read without it); rsg.adapt builds on the skills
    from rsg.adapt.composite import CompositePolicy
    from rsg.skills.base import Skill

VERSION = 1


class SkillRecord(BaseModel):
    """One skill in the manifest: what it is, its command, where its tensors are."""

    model_config = ConfigDict(extra="forbid")

    meta: SkillMeta
    command: tuple[float, float, float] = Field(description="vx (m/s), vy (m/s), wz (rad/s)")
    file: str = Field(description="skills/<name>.npz, inside the library")
    sha256: str

    @field_validator("file")
    @classmethod
    def _inside_the_library(cls, file: str) -> str:
        """A skill's file is ``skills/<name>.npz``: a record naming any other path (``..``, an
        absolute one, a subfolder) would make loading read, and replacing delete, a file
        outside the library."""
        path = PurePosixPath(file)
        if ("\\" in file or path.is_absolute() or len(path.parts) != 2
                or path.parts[0] != "skills" or path.name in (".", "..")
                or path.suffix != ".npz"):
            raise ValueError(f"a skill's file must be skills/<name>.npz, not {file!r}")
        return file

    def policy_fingerprint(self) -> str:
        """What decides a structured skill's actions, its family, kind, command and
        parameters, hashed: skills of one fingerprint act alike (adopted policies repeat).
        A composite's parts may carry trained residuals, so each composite is its own (the
        build stores no structured skill with a residual; one that did would need its
        weights hashed too)."""
        meta = self.meta
        digest = hashlib.sha256(f"{meta.family}/{meta.kind}/{self.command}/".encode())
        digest.update(np.asarray(meta.params, dtype=np.float64).tobytes())
        if meta.family == "composite":
            digest.update(meta.id.encode())
        return digest.hexdigest()[:16]


class Manifest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    version: int = VERSION
    skills: list[SkillRecord] = Field(default_factory=list)

    @field_validator("skills")
    @classmethod
    def _one_record_per_id(cls, skills: list[SkillRecord]) -> list[SkillRecord]:
        seen: set[str] = set()
        for record in skills:
            if record.meta.id in seen:
                raise ValueError(f"skill {record.meta.id!r} is listed twice")
            seen.add(record.meta.id)
        return skills


class LibraryError(ValueError):
    """A library that cannot be read: names the file and what is wrong with it."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def skill_arrays(skill: Skill | CompositePolicy, extra: dict[str, np.ndarray] | None = None
                 ) -> dict[str, np.ndarray]:
    """The tensors that define a skill (its torch state), plus ``extra`` arrays (contexts)."""
    arrays = {f"state/{k}": v.detach().cpu().numpy() for k, v in skill.state_dict().items()}
    return {**arrays, **(extra or {})}


class SkillLibrary:
    """A folder of skills; records are added one at a time, each write atomic."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.manifest = self._read_manifest()

    def _read_manifest(self) -> Manifest:
        path = self.root / MANIFEST
        if not path.exists():
            return Manifest()
        try:
            manifest = Manifest.model_validate(json.loads(path.read_text()))
        except (json.JSONDecodeError, ValidationError) as err:
            raise LibraryError(f"{path}: not a valid skill manifest: {err}") from err
        if manifest.version != VERSION:
            raise LibraryError(f"{path}: manifest version {manifest.version}, expected {VERSION}")
        return manifest

    @property
    def ids(self) -> list[str]:
        return [r.meta.id for r in self.manifest.skills]

    def __len__(self) -> int:
        return len(self.manifest.skills)

    def record(self, skill_id: str) -> SkillRecord:
        for r in self.manifest.skills:
            if r.meta.id == skill_id:
                return r
        raise KeyError(f"no skill {skill_id!r} in {self.root}")

    def first_of_policy(self, ids: Iterable[str]) -> dict[str, str]:
        """Each of ``ids`` -> the first of them that holds its policy
        (``SkillRecord.policy_fingerprint``; a skill that adopted another's acts as it does)."""
        first: dict[str, str] = {}
        return {sid: first.setdefault(self.record(sid).policy_fingerprint(), sid)
                for sid in ids}

    def add(self, skill: Skill | CompositePolicy, extra: dict[str, np.ndarray] | None = None
            ) -> SkillRecord:
        """Write the skill's file, then the manifest with its record (replacing one of the
        same id; records sorted by id, so a library's order does not depend on build order)."""
        if skill.params01.ndim != 1:
            raise ValueError(f"skill {skill.meta.id}: parameters of shape "
                             f"{tuple(skill.params01.shape)}, one row expected")
        buffer = io.BytesIO()
        # numpy's stubs: **arrays read as allow_pickle (a bool), hence the ignore
        np.savez(buffer, **skill_arrays(skill, extra))  # type: ignore[arg-type]
        digest = hashlib.sha256(buffer.getvalue()).hexdigest()
        rel = f"skills/{skill.meta.id}-{digest[:12]}.npz"  # a new name for new content
        with atomic_path(self.root / rel) as tmp:
            tmp.write_bytes(buffer.getvalue())
        command = tuple(float(v) for v in getattr(skill, "command", np.zeros(3)).tolist())
        record = SkillRecord(meta=skill.meta, command=command, file=rel, sha256=digest)
        old = [r for r in self.manifest.skills if r.meta.id == skill.meta.id]
        skills = sorted([r for r in self.manifest.skills if r.meta.id != skill.meta.id] + [record],
                        key=lambda r: r.meta.id)
        self._write_manifest(skills, dropped=[r for r in old if r.file != rel])
        return record

    def remove(self, skill_ids: list[str]) -> None:
        """Drop skills from the manifest, then their files."""
        drop = set(skill_ids)
        self._write_manifest([r for r in self.manifest.skills if r.meta.id not in drop],
                             dropped=[r for r in self.manifest.skills if r.meta.id in drop])

    def _write_manifest(self, skills: list[SkillRecord], dropped: list[SkillRecord]) -> None:
        manifest = Manifest(skills=skills)
        with atomic_path(self.root / MANIFEST) as tmp:
            tmp.write_text(manifest.model_dump_json(indent=1) + "\n")
        self.manifest = manifest
        for record in dropped:  # only now is the file no longer listed
            (self.root / record.file).unlink(missing_ok=True)

    def arrays(self, skill_id: str, names: Collection[str] | None = None
               ) -> dict[str, np.ndarray]:
        """A skill's arrays (only those of ``names`` it has, when given: the others are not
        read), after checking its file against the manifest's checksum."""
        record = self.record(skill_id)
        path = self.root / record.file
        if not path.is_file():
            raise LibraryError(f"{path}: missing (listed in {self.root / MANIFEST})")
        if _sha256(path) != record.sha256:
            raise LibraryError(f"{path}: checksum mismatch, the file is corrupt or was changed")
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files if names is None or k in names}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise LibraryError(f"{path}: not a readable skill file ({err})") from err

    def verify(self) -> list[str]:
        """Every skill file checked (present, checksum, readable, loads as its skill): one
        line per bad file, empty when all are good."""
        problems = []
        for record in self.manifest.skills:
            try:
                self.load(record.meta.id)
            except LibraryError as err:
                problems.append(str(err))
        return problems

    def load(self, skill_id: str) -> Skill | CompositePolicy:
        """Rebuild a skill (or a stored composite) from its record and tensors."""
        import torch

        from rsg.skills.gait import GaitSkill
        from rsg.skills.motion import JumpSkill, RollSkill, StandupSkill

        record = self.record(skill_id)
        arrays = self.arrays(skill_id)
        state = {k.removeprefix("state/"): torch.from_numpy(v) for k, v in arrays.items()
                 if k.startswith("state/")}
        residual = any(k.startswith("residual.") for k in state)
        if record.meta.family == "composite":
            from rsg.adapt.composite import CompositePolicy

            composite = CompositePolicy([self.load(p) for p in record.meta.parts],
                                        meta=record.meta)
            composite.load_state_dict(state)
            return composite
        try:
            if record.meta.family == "jump":
                skill: Skill = JumpSkill(record.meta, residual=residual)
            elif record.meta.family == "roll":
                skill = RollSkill(record.meta, residual=residual)
            elif record.meta.family == "standup":
                skill = StandupSkill(record.meta, residual=residual)
            else:
                skill = GaitSkill(record.meta, record.command, residual=residual)
        except ValueError as err:
            raise LibraryError(f"{self.root / MANIFEST}: {err}; the library was built by "
                               "another version of the skills: rebuild it") from err
        try:
            skill.load_state_dict(state)
        except RuntimeError as err:  # a tensor missing, extra or of another shape
            raise LibraryError(f"{self.root / record.file}: tensors that do not fit a "
                               f"{record.meta.family} skill ({' '.join(str(err).split())})"
                               ) from err
        return skill
