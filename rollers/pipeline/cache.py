"""A content-keyed cache of stage outputs that survives being killed at any instant.

Each stage output is a folder ``<root>/<stage>-<label>-<key16>/`` whose name carries the
stage key: a SHA-256 of the stage's inputs' identities (file fingerprints, keys of the
upstream stages), its parameters and its code version. A rerun after a change therefore
recomputes exactly the stages whose key changed, and everything downstream of them
(their keys include the upstream keys).

Atomicity: a stage writes into a private temporary folder ``.tmp-...`` and, once its
manifest is written, renames it onto the final name (``os.rename`` of a folder is atomic
on POSIX). A run killed midway leaves at most a ``.tmp-...`` folder, which the next run
ignores and removes; a final folder is always complete.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rollers.core import InputError, __version__
from rollers.core.jsonio import dumps_json, to_jsonable

MANIFEST = "manifest.json"
_SAMPLE_BYTES = 1 << 20  # head and tail bytes hashed per file: cheap on a 10 GB movie
_N_BLOCKS = 16  # blocks hashed through the middle of a large file
_BLOCK_BYTES = 1 << 16


@dataclass(frozen=True)
class StageSpec:
    """What determines a stage's output.

    Attributes
    ----------
    stage : str
        Stage name ("track", "lattice", "analyze", "compare", ...).
    label : str
        Which item it works on (the acquisition name, or "all").
    inputs : mapping
        Identities of the inputs: file fingerprints and upstream stage keys.
    params : mapping
        Every parameter that changes the output.
    version : str
        Code version of the stage; bump it when its output format or algorithm changes.
    """

    stage: str
    label: str
    inputs: Mapping[str, Any]
    params: Mapping[str, Any]
    version: str

    @property
    def key(self) -> str:
        """SHA-256 (hex) of the canonical JSON of the spec and the toolkit version."""
        payload = {
            "stage": self.stage,
            "inputs": self.inputs,
            "params": self.params,
            "version": self.version,
            "toolkit": __version__,
        }
        text = json.dumps(to_jsonable(payload), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def folder_name(self) -> str:
        """Final cache folder name: stage, label and the first 16 hex digits of the key."""
        return f"{self.stage}-{self.label}-{self.key[:16]}"


@dataclass(frozen=True)
class StageResult:
    """Where a stage's output lives and whether it came from the cache."""

    spec: StageSpec
    path: Path
    cached: bool
    seconds: float

    @property
    def key(self) -> str:
        """The stage key (see :attr:`StageSpec.key`)."""
        return self.spec.key


def fingerprint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Identity of a file or folder of frames from its content: sizes and sampled hashes.

    Hashing a whole 10 GB movie on every run would cost minutes; the size plus the head
    and tail megabyte and a few blocks spread through the file catch every edit a lab
    makes in practice (re-export, truncation, another file under the same name). Paths
    and modification times are left out on purpose, so that moving, copying or cloning
    an experiment folder keeps its cache valid.

    Parameters
    ----------
    path : path-like
        A file, or a folder (each regular file inside, in name order, is fingerprinted).

    Returns
    -------
    dict
        JSON-ready identity.
    """
    target = Path(path)
    if target.is_dir():
        files = sorted(p for p in target.iterdir() if p.is_file() and not p.name.startswith("."))
        digest = hashlib.sha256()
        for file in files:
            digest.update(json.dumps(_file_identity(file), sort_keys=True).encode())
        return {"kind": "folder", "n_files": len(files), "sha": digest.hexdigest()}
    if not target.is_file():
        raise InputError(f"{target}: no such file or folder")
    return {"kind": "file", **_file_identity(target)}


def _file_identity(file: Path) -> dict[str, Any]:
    size = file.stat().st_size
    digest = hashlib.sha256()
    with open(file, "rb") as handle:
        if size <= 2 * _SAMPLE_BYTES + _N_BLOCKS * _BLOCK_BYTES:
            digest.update(handle.read())
        else:
            digest.update(handle.read(_SAMPLE_BYTES))
            for k in range(1, _N_BLOCKS + 1):
                handle.seek(k * size // (_N_BLOCKS + 1))
                digest.update(handle.read(_BLOCK_BYTES))
            handle.seek(-_SAMPLE_BYTES, os.SEEK_END)
            digest.update(handle.read(_SAMPLE_BYTES))
    return {"name": file.name, "size": size, "sha": digest.hexdigest()}


class StageCache:
    """Folder of stage outputs keyed by :class:`StageSpec`.

    Parameters
    ----------
    root : path-like
        The cache folder (created if missing).
    log : callable, optional
        Called with one line per event (computed, cached, removed partial output).
    """

    def __init__(self, root: str | os.PathLike[str], log: Callable[[str], None] | None = None):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._log = log or (lambda line: None)

    def lookup(self, spec: StageSpec) -> Path | None:
        """The finished output folder of ``spec``, or None if it was never completed."""
        folder = self.root / spec.folder_name
        manifest = folder / MANIFEST
        if not manifest.is_file():
            return None
        try:
            stored = json.loads(manifest.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        return folder if stored.get("key") == spec.key else None

    def run(
        self, spec: StageSpec, compute: Callable[[Path], Mapping[str, Any] | None]
    ) -> StageResult:
        """Return the cached output of ``spec`` or compute it atomically.

        Parameters
        ----------
        spec : StageSpec
            What the output depends on.
        compute : callable
            ``compute(folder)`` writes the stage's files into ``folder`` (a fresh private
            folder) and may return extra JSON-ready facts stored in the manifest.

        Returns
        -------
        StageResult
        """
        start = time.perf_counter()
        found = self.lookup(spec)
        if found is not None:
            self._log(f"{spec.stage} [{spec.label}]: cached ({spec.folder_name})")
            return StageResult(spec, found, True, time.perf_counter() - start)
        tmp = self.root / f".tmp-{spec.folder_name}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir(parents=True)
        try:
            facts = compute(tmp) or {}
            manifest = {
                "key": spec.key,
                "stage": spec.stage,
                "label": spec.label,
                "inputs": spec.inputs,
                "params": spec.params,
                "version": spec.version,
                "toolkit": __version__,
                "seconds": time.perf_counter() - start,
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "facts": facts,
            }
            (tmp / MANIFEST).write_text(dumps_json(manifest, indent=1))
            final = self.root / spec.folder_name
            if final.exists():  # an older incomplete folder of the same key (pre-manifest)
                shutil.rmtree(final)
            os.rename(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        seconds = time.perf_counter() - start
        self._log(f"{spec.stage} [{spec.label}]: computed in {seconds:.1f} s ({spec.folder_name})")
        return StageResult(spec, final, False, seconds)

    def remove_partial(self) -> list[Path]:
        """Delete temporary folders left by killed runs (whose process is gone)."""
        removed = []
        for tmp in self.root.glob(".tmp-*"):
            pid = _pid_of(tmp.name)
            if pid is not None and pid != os.getpid() and _alive(pid):
                continue  # another live run is writing it
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
            self._log(f"removed partial output {tmp.name} of an interrupted run")
        return removed


def read_manifest(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest of a finished stage folder."""
    return json.loads((Path(folder) / MANIFEST).read_text())


def _pid_of(name: str) -> int | None:
    parts = name.rsplit("-", 2)
    with contextlib.suppress(ValueError, IndexError):
        return int(parts[-2])
    return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
