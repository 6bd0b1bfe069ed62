"""The still background of a movie (temporal median or minimum), to segment the posts from."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from rollers.core import InputError


def background_from_frames(
    frames: Iterable[np.ndarray],
    method: str = "median",
    max_frames: int = 51,
    seed: int = 0,
) -> np.ndarray:
    """The still background of a movie: temporal median or minimum of its frames.

    Rollers move; posts do not. The median (or, for rollers brighter than everything
    else, the minimum) over time removes the rollers and keeps the posts. Memory stays
    bounded: the minimum streams over every frame, the median keeps at most
    ``max_frames`` frames, evenly spaced when ``frames`` has a length (a list, a
    tifffile page sequence, a memory map), otherwise a uniform reservoir sample.

    Parameters
    ----------
    frames : iterable of ndarray (H, W)
    method : {"median", "min"}
    max_frames : int
        Frames kept for the median (>= 1).
    seed : int
        Seed of the reservoir sample (iterables without a length).

    Returns
    -------
    ndarray (H, W) float64
    """
    if method not in ("median", "min"):
        raise InputError(f"background method must be 'median' or 'min', got {method!r}")
    if int(max_frames) < 1:
        raise InputError(f"max_frames must be >= 1, got {max_frames}")
    if method == "min":
        return _streaming_min(frames)
    chosen = _sample_frames(frames, int(max_frames), seed)
    if not chosen:
        raise InputError("movie holds no frames")
    stack = np.stack(chosen)
    return np.median(stack, axis=0).astype(np.float64)


def _streaming_min(frames: Iterable[np.ndarray]) -> np.ndarray:
    low = None
    for frame in frames:
        array = _frame(frame, None if low is None else low.shape)
        low = array.astype(np.float64) if low is None else np.minimum(low, array)
    if low is None:
        raise InputError("movie holds no frames")
    return low


def _sample_frames(frames, max_frames: int, seed: int) -> list[np.ndarray]:
    if hasattr(frames, "__len__") and hasattr(frames, "__getitem__"):
        count = len(frames)
        if count == 0:
            return []
        picks = np.unique(np.linspace(0, count - 1, min(count, max_frames)).round().astype(int))
        first = _frame(frames[int(picks[0])], None)
        return [first] + [_frame(frames[int(k)], first.shape) for k in picks[1:]]
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    shape = None
    for index, frame in enumerate(frames):
        array = _frame(frame, shape)
        shape = array.shape
        if index < max_frames:
            kept.append(array)
        else:
            slot = int(rng.integers(0, index + 1))
            if slot < max_frames:
                kept[slot] = array
    return kept


def _frame(frame, shape) -> np.ndarray:
    array = np.asarray(frame)
    if array.ndim == 3 and array.shape[-1] in (3, 4):
        array = array[..., :3].mean(axis=-1)
    if array.ndim != 2:
        raise InputError(f"movie frames must be 2-D, got shape {array.shape}")
    if shape is not None and array.shape != shape:
        raise InputError(f"movie frames change shape: {shape} then {array.shape}")
    return array
