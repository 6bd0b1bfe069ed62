"""Detection of a movie's frames on a Dask cluster, chunk by chunk, resumably.

:func:`iter_locate_cluster` is :func:`tracking.detect.iter_locate_frames` with the chunks
of frames detected on the workers of an existing Dask cluster (``tcp://HOST:PORT``)
instead of local processes. It yields the chunks' features in frame order, so linking
downstream (:func:`tracking.link.link_feature_file`) sees exactly what a local run gives
and the tracks are the same.

Every chunk's features are written by this process, atomically (a temporary file renamed
into place), into a cache folder (:class:`ChunkStore`) keyed by the movie's identity, the
detection parameters and the chunking; a chunk already there is never submitted again. A
worker killed mid-run costs the chunks it was computing (the scheduler gives them to
another worker); a killed run, restarted with the same cache folder, computes only the
chunks that were not written. The workers need the movie at the same path (a shared file
system, or the same machine) and this toolkit installed; the results travel back through
the scheduler, so the cache folder needs no sharing.
"""

from __future__ import annotations

import hashlib
import json
import os
import queue
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from rollers.core import InputError

#: Bump when a chunk file's content would change for the same inputs.
CHUNK_FORMAT = "1"
#: Test hook: seconds a worker sleeps before each chunk (to kill things mid-run).
_DELAY_ENV = "ROLLERS_TEST_CHUNK_DELAY_S"


class ChunkStore:
    """One folder of per-chunk feature tables (Parquet), for one movie and parameter set.

    ``root / <key>`` where the key hashes the movie's path, size and modification time,
    the detection parameters and the chunk list, so a changed movie or parameter never
    reads stale chunks. Files appear whole or not at all (write, then rename).
    """

    def __init__(self, root: str | os.PathLike[str], identity: dict[str, Any]) -> None:
        self._identity = json.dumps(identity, sort_keys=True, default=str)
        self.key = hashlib.sha256(self._identity.encode()).hexdigest()[:16]
        self.folder = Path(root) / self.key
        # Made at the first write: a refused run (no scheduler there) leaves nothing.
        for leftover in self.folder.glob(".*.part"):
            leftover.unlink(missing_ok=True)

    def path(self, index: int) -> Path:
        return self.folder / f"chunk-{index:06d}.parquet"

    def has(self, index: int) -> bool:
        return self.path(index).exists()

    def write(self, index: int, features: pd.DataFrame) -> None:
        if not self.folder.exists():
            self.folder.mkdir(parents=True, exist_ok=True)
            _atomic_write_bytes(self.folder / "identity.json", self._identity.encode())
        target = self.path(index)
        partial = target.with_name(f".{target.name}.{os.getpid()}.part")
        features.to_parquet(partial, index=False)
        os.replace(partial, target)

    def read(self, index: int) -> pd.DataFrame:
        return pd.read_parquet(self.path(index))


def movie_identity(path: str) -> dict[str, Any]:
    """The movie's path, size and modification time (a folder: of its entries)."""
    target = Path(path)
    if target.is_dir():
        entries = sorted(target.iterdir())
        stats = [(e.name, e.stat().st_size, e.stat().st_mtime_ns) for e in entries]
        return {"path": str(target.resolve()), "entries": stats}
    stat = target.stat()
    return {"path": str(target.resolve()), "size": stat.st_size, "mtime": stat.st_mtime_ns}


def connect(scheduler: str):
    """A Dask client of the scheduler at ``scheduler`` (``tcp://HOST:PORT``)."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError(
            "--scheduler needs dask.distributed: pip install 'dask[distributed]'"
        ) from None
    try:
        return Client(scheduler, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError(f"--scheduler {scheduler}: cannot connect ({error})") from None


def iter_locate_cluster(
    movie_path: str,
    spec: dict[str, Any],
    frame_list: Sequence[int],
    *,
    scheduler: str,
    cache_dir: str | os.PathLike[str],
    diameter: int,
    engine: str = "fast",
    chunk_size: int = 32,
    progress_update=None,
    **params: Any,
) -> Iterator[pd.DataFrame]:
    """Features chunk by chunk, in frame order, detected on the cluster at ``scheduler``.

    Parameters
    ----------
    movie_path : str
        The movie, as the workers will open it.
    spec : dict
        :attr:`tracking.io.Movie.spec` of the open movie (what a worker reopens).
    frame_list : sequence of int
        Frames to detect, increasing.
    scheduler : str
        Address of a running Dask scheduler.
    cache_dir : path-like
        Where the per-chunk tables are kept (see :class:`ChunkStore`).
    diameter, engine, chunk_size, **params
        As :func:`tracking.detect.iter_locate_frames`.
    progress_update : callable, optional
        Called with the number of frames of each chunk as it is yielded.

    Yields
    ------
    DataFrame
        One chunk's features (trackpy's columns), ``attrs["n_frames"]`` its frame count
        and ``attrs["cached"]`` whether it came from the cache folder.
    """
    frame_list = [int(f) for f in frame_list]
    chunks = [frame_list[i : i + chunk_size] for i in range(0, len(frame_list), chunk_size)]
    identity = {
        "format": CHUNK_FORMAT,
        "movie": movie_identity(movie_path),
        "diameter": int(diameter),
        "engine": engine,
        "params": params,
        "chunks": [(c[0], c[-1], len(c)) for c in chunks],
    }
    store = ChunkStore(cache_dir, identity)
    pending = [i for i in range(len(chunks)) if not store.has(i)]
    client = connect(scheduler) if pending else None
    written: queue.Queue = queue.Queue()
    failure: list[BaseException] = []
    futures = []
    try:
        if pending:
            futures = [
                client.submit(
                    _cluster_chunk,
                    spec,
                    chunks[i],
                    int(diameter),
                    engine,
                    params,
                    key=f"rollers-locate-{store.key}-{i}",
                    pure=False,
                )
                for i in pending
            ]
            index_of = {future.key: i for future, i in zip(futures, pending, strict=True)}
            writer = threading.Thread(
                target=_write_as_completed,
                args=(client, futures, index_of, store, written, failure),
                name="rollers-chunk-writer",
                daemon=True,
            )
            writer.start()
        waiting = set(pending)
        done = {i for i in range(len(chunks)) if i not in waiting}
        for index, chunk in enumerate(chunks):
            while index not in done:
                if failure:
                    raise failure[0]
                try:
                    done.add(written.get(timeout=0.5))
                except queue.Empty:
                    continue
            features = store.read(index)
            features.attrs["n_frames"] = len(chunk)
            features.attrs["cached"] = index not in waiting
            if progress_update is not None:
                progress_update(len(chunk))
            yield features
    finally:
        if client is not None:
            for future in futures:
                if not future.done():
                    future.cancel()
            client.close()


def _write_as_completed(client, futures, index_of, store, written, failure) -> None:
    from distributed import as_completed

    try:
        for future in as_completed(futures, loop=client.loop):
            features = future.result()
            index = index_of[future.key]
            store.write(index, features)
            future.release()
            written.put(index)
    except BaseException as error:  # handed to the consuming thread
        failure.append(
            error
            if isinstance(error, InputError)
            else InputError(f"a detection task failed on the cluster: {error}")
        )


_OPEN = threading.local()


def _cluster_chunk(
    spec: dict[str, Any], chunk: list[int], diameter: int, engine: str, params: dict[str, Any]
) -> pd.DataFrame:
    """Run on a Dask worker: locate one chunk of frames (movie opened once per worker)."""
    import cv2
    from rollers.tracking.detect import _locate_chunk
    from rollers.tracking.io import open_movie

    cv2.setNumThreads(1)
    delay = float(os.environ.get(_DELAY_ENV, "0") or 0)
    if delay > 0:
        time.sleep(delay)
    # One reader per worker thread (readers seek in their file).
    movies = _OPEN.__dict__.setdefault("movies", {})
    movie = movies.get(spec["path"])
    if movie is None:
        movie = movies[spec["path"]] = open_movie(spec["path"])
    features = _locate_chunk(movie, chunk, diameter, engine, params)
    features.attrs = {}
    return features


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    partial = path.with_name(f".{path.name}.{os.getpid()}.part")
    partial.write_bytes(data)
    os.replace(partial, path)
