"""The files a robot is made of: its MJCF, every file that MJCF includes, and every asset it names.

A robot's MJCF is an input like any other (quad.store.io): before MuJoCo opens anything, every
file it will read is found here, checked with ``stat`` (a regular file of bounded size: a FIFO, a
device or a huge sparse file is refused in one line, never opened, never read whole) and read
through the bounded reader. Their bytes give the robot's digest, which enters the rollouts'
fingerprint, every log's metadata and (through ``robot.files_dir``) DVC's view of the study, so an
edit to the trunk's mass or to a mesh in an included file is seen everywhere.

What MuJoCo reads, and so what is found (MuJoCo 3.x's rules, checked in tests/test_robot_files.py):

- ``<include file=F/>``, recursively: F relative to the main file's folder, or, where nothing is
  there, to the including file's folder (an absolute F as it is);
- the ``file`` attributes of ``mesh``, ``hfield``, ``skin`` and ``texture`` (and a cube texture's
  ``fileright`` ... ``fileback``), relative to ``compiler/@meshdir`` (meshes, skins, height fields)
  or ``compiler/@texturedir`` (textures), else ``compiler/@assetdir``, themselves relative to the
  main file's folder; an asset ``model``'s file relative to the main file's folder.

The digest is the sha256 of each file's reference (the main file's is empty, so moving or renaming
a robot's folder keeps it) with the sha256 of its bytes, in the order found.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import xml.etree.ElementTree as ET
from pathlib import Path

from quad.config import ConfigError
from quad.store.io import InputFileError, read_input_bytes

MJCF_MAX_BYTES = 1 << 26
"""The bound on one MJCF file (the main one or an included one): 64 MiB."""
ASSET_MAX_BYTES = 1 << 28
"""The bound on one asset (a mesh, a height field, a texture): 256 MiB."""
TOTAL_MAX_BYTES = 1 << 30
"""The bound on all of a robot's files together: 1 GiB."""
MAX_FILES = 4096
"""At most this many files make a robot (includes and assets)."""
MAX_INCLUDE_DEPTH = 32
"""Includes nested deeper than this are refused (MuJoCo has no bound; a loop would have none)."""

_ASSET_DIRS = {"mesh": "meshdir", "skin": "meshdir", "hfield": "meshdir", "texture": "texturedir", "model": ""}
_TEXTURE_FILES = ("file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback")


class RobotFilesError(ConfigError):
    """A robot file (or one it names) that cannot be read as one: one line naming it."""


@dataclasses.dataclass(frozen=True)
class RobotFile:
    """One file of a robot: ``ref`` as the MJCF names it ("" for the main file), where it is, its sha256."""

    ref: str
    path: Path
    kind: str          # "mjcf" (the main file or an include) or the asset's element ("mesh", "texture", ...)
    sha256: str
    size: int


@dataclasses.dataclass(frozen=True)
class RobotFiles:
    """The main MJCF and what it reads, in the order found; digest: sha256 (hex) over them."""

    main: Path
    files: tuple[RobotFile, ...]
    digest: str

    @property
    def paths(self) -> tuple[Path, ...]:
        return tuple(f.path for f in self.files)


def robot_files(main: str | Path, *, field: str = "robot.model") -> RobotFiles:
    """Every file the MJCF at ``main`` makes MuJoCo read, checked and hashed (module docstring).

    Raises RobotFilesError naming ``field`` and the file: a missing file, a special file, one over
    its bound, an include loop or nesting over MAX_INCLUDE_DEPTH, XML that does not parse."""
    main = Path(main)
    reader = _Reader(main.parent, field)
    root = reader.mjcf(main, ref="", depth=0, chain=())
    dirs = _compiler_dirs(root)
    for element in root.iter():
        tag = element.tag if isinstance(element.tag, str) else ""
        if tag not in _ASSET_DIRS:
            continue
        for attr in (_TEXTURE_FILES if tag == "texture" else ("file",)):
            ref = element.get(attr)
            if ref:
                folder = (dirs.get(_ASSET_DIRS[tag]) or dirs.get("assetdir") or "") if _ASSET_DIRS[tag] else ""
                reader.asset(ref, folder, tag)
    digest = hashlib.sha256(json.dumps([[f.ref, f.sha256] for f in reader.files]).encode()).hexdigest()
    return RobotFiles(main=main, files=tuple(reader.files), digest=digest)


class _Reader:
    """Reads the files in turn, keeping the running totals the bounds apply to."""

    def __init__(self, base: Path, field: str):
        self.base, self.field = base, field
        self.files: list[RobotFile] = []
        self.total = 0

    def _fail(self, what: str) -> RobotFilesError:
        return RobotFilesError(f"{self.field}: {what}")

    def read(self, path: Path, ref: str, kind: str, max_bytes: int) -> bytes:
        if len(self.files) >= MAX_FILES:
            raise self._fail(f"{path}: more than {MAX_FILES} files make this robot")
        what = "robot MJCF" if kind == "mjcf" else f"{kind} file of the robot"
        try:
            data = read_input_bytes(path, what=what, max_bytes=min(max_bytes, TOTAL_MAX_BYTES - self.total))
        except InputFileError as exc:
            named = f" (named {ref!r} in the MJCF)" if ref else ""
            raise self._fail(f"{exc}{named}") from None
        self.total += len(data)
        self.files.append(RobotFile(ref=ref, path=path, kind=kind, sha256=hashlib.sha256(data).hexdigest(),
                                    size=len(data)))
        return data

    def mjcf(self, path: Path, *, ref: str, depth: int, chain: tuple[Path, ...]) -> ET.Element:
        """The file's XML root with its includes expanded in place (as MuJoCo's parser does)."""
        resolved = path.resolve()
        if resolved in chain:
            raise self._fail(f"{path}: includes itself (through {' -> '.join(p.name for p in chain)})")
        if depth > MAX_INCLUDE_DEPTH:
            raise self._fail(f"{path}: includes nested more than {MAX_INCLUDE_DEPTH} deep")
        data = self.read(path, ref, "mjcf", MJCF_MAX_BYTES)
        try:
            root = ET.fromstring(data)
        except ET.ParseError as exc:
            raise self._fail(f"{path}: not XML ({exc})") from None
        except RecursionError:
            raise self._fail(f"{path}: XML nested too deep to read") from None
        self._expand(root, path, depth, (*chain, resolved))
        return root

    def _expand(self, element: ET.Element, path: Path, depth: int, chain: tuple[Path, ...]) -> None:
        """Replace each <include> under ``element`` by the children of the file it names."""
        stack = [element]
        while stack:
            parent = stack.pop()
            children: list[ET.Element] = []
            for child in parent:
                if child.tag != "include":
                    children.append(child)
                    stack.append(child)
                    continue
                ref = child.get("file")
                if not ref:
                    raise self._fail(f"{path}: an <include> without a file")
                children.extend(self.mjcf(self._locate(ref, path.parent), ref=ref, depth=depth + 1, chain=chain))
            parent[:] = children

    def _locate(self, ref: str, including_dir: Path) -> Path:
        candidate = Path(ref)
        if candidate.is_absolute():
            return candidate
        first = self.base / candidate
        if first.exists() or not (including_dir / candidate).exists():
            return first
        return including_dir / candidate

    def asset(self, ref: str, folder: str, kind: str) -> None:
        candidate = Path(ref)
        path = candidate if candidate.is_absolute() else self.base / folder / candidate
        if any(f.path == path for f in self.files):
            return
        self.read(path, ref, kind, ASSET_MAX_BYTES)


def _compiler_dirs(root: ET.Element) -> dict[str, str]:
    """meshdir, texturedir, assetdir of the (expanded) model's compiler elements; the first set wins."""
    dirs: dict[str, str] = {}
    for compiler in root.iter("compiler"):
        for name in ("meshdir", "texturedir", "assetdir"):
            value = compiler.get(name)
            if value and name not in dirs:
                dirs[name] = value
    return dirs


PACKAGED_FILES_DIR = "quad/robot"
"""robot.files_dir of a packaged robot: the package's folder, as dvc.yaml names it."""


def check_files_dir(files: RobotFiles, files_dir: str, *, packaged: bool) -> None:
    """Refuse a robot.files_dir that does not hold every file of the robot (DVC would miss an edit).

    A packaged robot's folder is the package's (PACKAGED_FILES_DIR); a user's must contain the MJCF
    and every file it includes or names (resolved, so a link out of the folder counts as out)."""
    if packaged:
        if files_dir.rstrip("/") != PACKAGED_FILES_DIR:
            raise RobotFilesError(f"robot.files_dir: {files_dir!r} for a packaged robot; it is {PACKAGED_FILES_DIR!r}")
        return
    folder = Path(files_dir).resolve()
    if not folder.is_dir():
        raise RobotFilesError(f"robot.files_dir: {files_dir!r} is not a folder")
    for f in files.files:
        if not f.path.resolve().is_relative_to(folder):
            raise RobotFilesError(f"robot.files_dir: {files_dir!r} does not hold {f.path} (a {f.kind} file of "
                                  f"robot.model), so DVC would not see an edit to it")
