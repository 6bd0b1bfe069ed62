"""The experiment description: one TOML file (or a folder of them) naming movies and settings.

A lab writes down once what it recorded; :func:`load_experiment` checks all of it (unknown
keys, wrong types or units, missing files, a movie whose frames disagree in size with its
post image) before any work starts, so that a long run never dies on a typo at hour two.

Example (every length may carry a unit; a bare number is in the unit shown)::

    name = "posts-2026-12"            # optional, defaults to the file name

    [camera]
    pixel_size = "1.15 um/px"          # or 1.15 (um/px)
    fps = "188 Hz"                     # or 188 (frames per second)

    [sample]
    roller_radius = "2.4 um"           # a
    post_radius = "10 um"              # b (hard core)
    interaction_range = "20 um"        # l, optional: measured from the radial density

    [detection]                        # optional overrides for tracking.track_movie
    diameter = 5

    [segmentation]                     # optional overrides for the post segmentation

    [analysis]                         # optional overrides for analysis.summarize

    [compare]
    source = "reference"               # or "simulate" (simulated on the spot)
    fallback = "simulate"              # optional: simulate where the reference cannot serve

    [dask]                             # optional: detect the frames on a Dask cluster
    scheduler = "tcp://10.0.0.5:8786"

    [[movie]]
    name = "rho0.21"
    path = "movie_021.tif"             # a file or a folder of frames
    posts = "posts_021.png"            # or "from_movie" (segment the movie's background)

Paths are relative to the TOML file. Every ``[[movie]]`` entry may override ``camera``,
``sample``, ``detection`` and ``segmentation`` keys for itself (e.g. ``fps = 100``).
"""

from __future__ import annotations

import inspect
import math
import os
import re
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rollers.core import InputError

#: Allowed units per physical quantity, with the factor converting them to the canonical one.
LENGTH_UNITS_UM = {"um": 1.0, "µm": 1.0, "micron": 1.0, "nm": 1e-3, "mm": 1e3, "m": 1e6}
PIXEL_SIZE_UNITS = {f"{unit}/px": factor for unit, factor in LENGTH_UNITS_UM.items()}
RATE_UNITS_HZ = {"hz": 1.0, "fps": 1.0, "1/s": 1.0, "/s": 1.0, "khz": 1e3}

POSTS_FROM_MOVIE = "from_movie"
COMPARE_SOURCES = ("reference", "simulate")

_TOP_KEYS = {
    "name",
    "description",
    "camera",
    "sample",
    "detection",
    "segmentation",
    "analysis",
    "compare",
    "dask",
    "movie",
}
_DASK_KEYS = {"scheduler"}
_CAMERA_KEYS = {"pixel_size", "fps"}
_SAMPLE_KEYS = {"roller_radius", "post_radius", "interaction_range"}
_ANALYSIS_KEYS = {
    "n_bootstrap",
    "seed",
    "lag_frames",
    "correct_localization_error",
    "subtract_drift",
}
_COMPARE_KEYS = {"source", "fallback", "n_particles", "n_realizations", "t_max", "seed"}
#: What [compare] fallback may name: the source used where the requested one cannot serve.
COMPARE_FALLBACKS = ("simulate",)
_MOVIE_KEYS = {"name", "path", "posts", "frames"} | _CAMERA_KEYS | _SAMPLE_KEYS
_MOVIE_TABLES = {"detection", "segmentation"}
# Set from [camera] and [sample] or by the pipeline itself, never as overrides.
_RESERVED = {
    "path",
    "movie",
    "image",
    "frames",
    "raw_image",
    "pixel_size_um",
    "fps",
    "post_radius_um",
    "roller_radius_um",
    "roller_diameter_um",
    "interaction_range_um",
    "progress",
    "self",
}
_UNIONS = (typing.Union, types.UnionType)
_QUANTITY = re.compile(r"^\s*([-+0-9.eE]+)\s*(\S.*?)?\s*$")


@dataclass(frozen=True)
class Acquisition:
    """One movie and everything needed to analyse it, resolved and checked.

    Attributes
    ----------
    name : str
        Label used in the report and in cache folder names (unique within the experiment).
    movie : pathlib.Path
        The movie: a file (TIFF, AVI, MP4...) or a folder of frames.
    posts : pathlib.Path or None
        Picture of the post lattice; None to segment the movie's background instead.
    pixel_size_um : float
        Camera calibration, um per pixel.
    fps : float
        Frame rate, frames per second.
    roller_radius_um, post_radius_um : float
        Roller radius a and post (hard-core) radius b, in um.
    interaction_range_um : float or None
        Interaction range l if given; None to measure it from the radial density.
    frames : (start, stop) or None
        Only use frames ``start <= k < stop`` of the movie.
    detection, segmentation : dict
        Keyword overrides passed to the tracking and segmentation functions.
    """

    name: str
    movie: Path
    posts: Path | None
    pixel_size_um: float
    fps: float
    roller_radius_um: float
    post_radius_um: float
    interaction_range_um: float | None = None
    frames: tuple[int, int] | None = None
    detection: dict[str, Any] = field(default_factory=dict)
    segmentation: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """The acquisition as JSON-ready values (for the report and the cache keys)."""
        return {
            "name": self.name,
            "movie": str(self.movie),
            "posts": POSTS_FROM_MOVIE if self.posts is None else str(self.posts),
            "pixel_size_um": self.pixel_size_um,
            "fps": self.fps,
            "roller_radius_um": self.roller_radius_um,
            "post_radius_um": self.post_radius_um,
            "interaction_range_um": self.interaction_range_um,
            "frames": None if self.frames is None else list(self.frames),
            "detection": dict(self.detection),
            "segmentation": dict(self.segmentation),
        }


@dataclass(frozen=True)
class Experiment:
    """A set of acquisitions (one per movie, e.g. one per obstacle density) and shared settings.

    Attributes
    ----------
    name : str
        Title of the report.
    sources : tuple of pathlib.Path
        The TOML file(s) it was read from.
    acquisitions : tuple of Acquisition
        The movies, in the order written.
    analysis : dict
        Keyword overrides for the analysis.
    compare : dict
        Settings of the comparison with the model (``source`` = "reference" or "simulate").
    description : str
        Free text shown in the report.
    dask : dict
        ``[dask] scheduler``: the address of a Dask scheduler on which the movies'
        frames are detected (``rollers run --scheduler`` overrides it).
    """

    name: str
    sources: tuple[Path, ...]
    acquisitions: tuple[Acquisition, ...]
    analysis: dict[str, Any] = field(default_factory=dict)
    compare: dict[str, Any] = field(default_factory=lambda: {"source": "reference"})
    description: str = ""
    dask: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """The experiment as JSON-ready values."""
        return {
            "name": self.name,
            "description": self.description,
            "sources": [str(p) for p in self.sources],
            "analysis": dict(self.analysis),
            "compare": dict(self.compare),
            "acquisitions": [a.describe() for a in self.acquisitions],
        }


def parse_quantity(key: str, value: object, units: Mapping[str, float], default_unit: str) -> float:
    """Convert a TOML value (bare number or ``"number unit"``) to the canonical unit.

    Parameters
    ----------
    key : str
        Dotted key, named in error messages (e.g. ``"camera.pixel_size"``).
    value : int, float or str
        A bare number is taken in ``default_unit``; a string must be ``"<number> <unit>"``.
    units : mapping
        Accepted unit spellings (lower case) and their factor to the canonical unit.
    default_unit : str
        The canonical unit, for bare numbers and messages.

    Returns
    -------
    float
        The value in the canonical unit, checked finite and > 0.
    """
    accepted = ", ".join(sorted({u for u in units if u.isascii()}))
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise InputError(
            f"{key}: expected a number (in {default_unit}) or a string like "
            f"'1.0 {default_unit}', got {type(value).__name__} {value!r}"
        )
    if isinstance(value, str):
        match = _QUANTITY.match(value)
        if match is None:
            raise InputError(f"{key}: cannot read {value!r}; expected '<number> <unit>'")
        unit = (match.group(2) or default_unit).strip().lower().replace(" ", "")
        if unit not in units:
            raise InputError(f"{key}: unit {match.group(2)!r} is not one of {accepted}")
        try:
            number = float(match.group(1)) * units[unit]
        except ValueError:
            raise InputError(f"{key}: cannot read the number in {value!r}") from None
    else:
        number = float(value)
    if not math.isfinite(number) or number <= 0:
        raise InputError(f"{key}: must be a finite number > 0, got {value!r}")
    return number


def load_experiment(
    path: str | os.PathLike[str],
    *,
    check_files: bool = True,
    probe_shapes: bool = True,
    detection_signature: Callable[..., Any] | set[str] | None = None,
    segmentation_signature: Callable[..., Any] | set[str] | None = None,
) -> Experiment:
    """Read and check an experiment description: a TOML file or a folder of TOML files.

    Parameters
    ----------
    path : path-like
        A ``.toml`` file, or a folder whose ``*.toml`` files are read in name order and
        merged (their movies are concatenated; ``analysis``/``compare`` come from the first).
    check_files : bool
        Check that every movie and post image exists.
    probe_shapes : bool
        Open every movie and post image (headers only where the format allows) and check
        that their frame sizes agree.
    detection_signature, segmentation_signature : callable, optional
        Functions whose keyword parameters are the allowed ``[detection]`` and
        ``[segmentation]`` keys; by default the toolkit's own tracking and segmentation
        functions (see :mod:`rollers.pipeline.stages`).

    Returns
    -------
    Experiment

    Raises
    ------
    InputError
        Naming the file and key at fault, before any work is done.
    """
    root = Path(path)
    if root.is_dir():
        files = sorted(root.glob("*.toml"))
        if not files:
            raise InputError(f"{root}: folder holds no .toml experiment description")
    elif root.is_file():
        files = [root]
    else:
        raise InputError(f"{root}: no such experiment file or folder")
    if detection_signature is None or segmentation_signature is None:
        detection_signature = detection_signature or detection_function()
        segmentation_signature = segmentation_signature or segmentation_function()
    parts = [_read_one(file, detection_signature, segmentation_signature) for file in files]
    experiment = _merge(parts, files)
    if check_files:
        for acquisition in experiment.acquisitions:
            _check_exists(acquisition)
    if check_files and probe_shapes:
        for acquisition in experiment.acquisitions:
            check_frame_sizes(acquisition)
    return experiment


def check_frame_sizes(acquisition: Acquisition) -> None:
    """Raise if the movie's frames and the post image differ in size (rows, columns)."""
    if acquisition.posts is None:
        return
    from rollers.tracking.io import open_movie
    from rollers.tracking.picture import picture_shape

    movie = open_movie(acquisition.movie)
    try:
        movie_shape = tuple(int(v) for v in movie.shape[:2])
    finally:
        movie.close()
    posts_shape = picture_shape(acquisition.posts, what="post image")
    if tuple(movie_shape[:2]) != tuple(posts_shape[:2]):
        raise InputError(
            f"{acquisition.movie}: frames are {movie_shape[1]}x{movie_shape[0]} px but the post "
            f"image {acquisition.posts} is {posts_shape[1]}x{posts_shape[0]} px "
            f"(movie '{acquisition.name}')"
        )


def _read_one(
    file: Path,
    detection_fn: Callable[..., Any] | set[str],
    segmentation_fn: Callable[..., Any] | set[str],
) -> dict[str, Any]:
    try:
        raw = tomllib.loads(file.read_text())
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{file}: not valid TOML ({error})") from None
    _reject_unknown(file, "", raw, _TOP_KEYS)
    camera = _table(file, raw, "camera", _CAMERA_KEYS)
    sample = _table(file, raw, "sample", _SAMPLE_KEYS)
    detection = _overrides(file, raw, "detection", detection_fn)
    segmentation = _overrides(file, raw, "segmentation", segmentation_fn)
    analysis = _analysis(file, raw)
    compare = _compare(file, raw)
    dask = _table(file, raw, "dask", _DASK_KEYS)
    if not isinstance(dask.get("scheduler", ""), str):
        raise InputError(f"{file}: dask.scheduler must be an address like 'tcp://HOST:8786'")
    movies = raw.get("movie")
    if not isinstance(movies, list) or not movies:
        raise InputError(f"{file}: needs at least one [[movie]] entry with a 'path'")
    acquisitions = [
        _acquisition(
            file,
            index,
            entry,
            camera,
            sample,
            detection,
            segmentation,
            detection_fn,
            segmentation_fn,
        )
        for index, entry in enumerate(movies)
    ]
    name = raw.get("name", file.stem)
    description = raw.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise InputError(f"{file}: '{key}' must be a string, got {value!r}")
    return {
        "name": name,
        "description": description,
        "analysis": analysis,
        "compare": compare,
        "dask": dask,
        "acquisitions": acquisitions,
    }


def _acquisition(
    file: Path,
    index: int,
    entry: object,
    camera: Mapping[str, Any],
    sample: Mapping[str, Any],
    detection: Mapping[str, Any],
    segmentation: Mapping[str, Any],
    detection_fn: Callable[..., Any],
    segmentation_fn: Callable[..., Any],
) -> Acquisition:
    where = f"movie[{index}]"
    if not isinstance(entry, dict):
        raise InputError(f"{file}: {where} must be a table, got {entry!r}")
    _reject_unknown(file, where, entry, _MOVIE_KEYS | _MOVIE_TABLES)
    if "path" not in entry:
        raise InputError(f"{file}: {where} has no 'path' (the movie file or frame folder)")
    merged = {**camera, **sample, **{k: v for k, v in entry.items() if k not in _MOVIE_TABLES}}
    for key, section in (
        ("pixel_size", "camera"),
        ("fps", "camera"),
        ("roller_radius", "sample"),
        ("post_radius", "sample"),
    ):
        if key not in merged:
            raise InputError(f"{file}: missing {section}.{key} (or {where}.{key})")
    movie = _resolve(file, where, "path", entry["path"])
    posts_value = entry.get("posts", POSTS_FROM_MOVIE)
    posts = None if posts_value == POSTS_FROM_MOVIE else _resolve(file, where, "posts", posts_value)
    own_detection = _overrides(file, entry, "detection", detection_fn, prefix=f"{where}.")
    own_segmentation = _overrides(file, entry, "segmentation", segmentation_fn, prefix=f"{where}.")
    name = entry.get("name", movie.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.+-]+", name):
        raise InputError(
            f"{file}: {where}.name must be letters, digits and . _ + - only, got {name!r}"
        )
    return Acquisition(
        name=name,
        movie=movie,
        posts=posts,
        pixel_size_um=_q(file, where, merged, "pixel_size", PIXEL_SIZE_UNITS, "um/px"),
        fps=_q(file, where, merged, "fps", RATE_UNITS_HZ, "Hz"),
        roller_radius_um=_q(file, where, merged, "roller_radius", LENGTH_UNITS_UM, "um"),
        post_radius_um=_q(file, where, merged, "post_radius", LENGTH_UNITS_UM, "um"),
        interaction_range_um=(
            _q(file, where, merged, "interaction_range", LENGTH_UNITS_UM, "um")
            if "interaction_range" in merged
            else None
        ),
        frames=_frames(file, where, entry.get("frames")),
        detection={**detection, **own_detection},
        segmentation={**segmentation, **own_segmentation},
    )


def _q(
    file: Path,
    where: str,
    merged: Mapping[str, Any],
    key: str,
    units: Mapping[str, float],
    default_unit: str,
) -> float:
    section = "camera" if key in _CAMERA_KEYS else "sample"
    try:
        return parse_quantity(key, merged[key], units, default_unit)
    except InputError as error:
        raise InputError(f"{file}: {section}.{error} ({where})") from None


def _frames(file: Path, where: str, value: object) -> tuple[int, int] | None:
    if value is None:
        return None
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        and 0 <= value[0] < value[1]
    )
    if not ok:
        raise InputError(f"{file}: {where}.frames must be [start, stop] with 0 <= start < stop")
    return (int(value[0]), int(value[1]))


def _resolve(file: Path, where: str, key: str, value: object) -> Path:
    if not isinstance(value, str) or not value:
        raise InputError(f"{file}: {where}.{key} must be a path string, got {value!r}")
    candidate = Path(value).expanduser()
    return candidate if candidate.is_absolute() else (file.parent / candidate).resolve()


def _check_exists(acquisition: Acquisition) -> None:
    if not acquisition.movie.exists():
        raise InputError(f"{acquisition.movie}: movie not found (movie '{acquisition.name}')")
    if acquisition.posts is not None and not acquisition.posts.is_file():
        raise InputError(
            f"{acquisition.posts}: post image not found (movie '{acquisition.name}'); "
            f'give a picture of the posts or posts = "{POSTS_FROM_MOVIE}"'
        )


def _reject_unknown(file: Path, where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        prefix = f"{where}." if where else ""
        listed = ", ".join(sorted(allowed))
        raise InputError(f"{file}: unknown key '{prefix}{unknown[0]}'; allowed here: {listed}")


def _table(file: Path, raw: Mapping[str, Any], name: str, allowed: set[str]) -> dict[str, Any]:
    table = _plain_table(file, raw, name)
    _reject_unknown(file, name, table, allowed)
    return table


def _plain_table(file: Path, raw: Mapping[str, Any], name: str) -> dict[str, Any]:
    table = raw.get(name, {})
    if not isinstance(table, dict):
        raise InputError(f"{file}: '{name}' must be a table ([{name}]), got {table!r}")
    return dict(table)


def _overrides(
    file: Path,
    raw: Mapping[str, Any],
    name: str,
    function: Callable[..., Any],
    prefix: str = "",
) -> dict[str, Any]:
    """Keyword overrides for ``function``: keys must be among its keyword parameters."""
    table = _plain_table(file, raw, name)
    allowed = _keyword_names(function)
    if allowed is not None:
        _reject_unknown(file, f"{prefix}{name}", table, allowed)
    _check_override_types(file, f"{prefix}{name}", table, function)
    return table


def _keyword_names(function: Callable[..., Any] | set[str]) -> set[str] | None:
    """Names a caller may pass by keyword; None when the function takes ``**kwargs``."""
    if isinstance(function, set):
        return function - _RESERVED
    try:
        parameters = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return None
    return {
        p.name
        for p in parameters
        if p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        and p.name not in _RESERVED
    }


def _analysis(file: Path, raw: Mapping[str, Any]) -> dict[str, Any]:
    """``[analysis]``: every value's type and range checked here, not after tracking."""
    analysis = _table(file, raw, "analysis", _ANALYSIS_KEYS)
    for key, low in (("n_bootstrap", 0), ("seed", 0), ("lag_frames", 1)):
        value = analysis.get(key)
        if value is None:
            continue
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise InputError(f"{file}: analysis.{key} must be an integer >= {low}, got {value!r}")
    value = analysis.get("correct_localization_error")
    if value is not None and not isinstance(value, bool):
        raise InputError(
            f"{file}: analysis.correct_localization_error must be true or false, got {value!r}"
        )
    return analysis


def _check_override_types(
    file: Path, where: str, table: Mapping[str, Any], function: Callable[..., Any] | set[str]
) -> None:
    """Each override must have the type the function declares (or its default has)."""
    sources = getattr(function, "typed", None) or ([] if isinstance(function, set) else [function])
    for source in sources:
        try:
            hints = typing.get_type_hints(source)
        except Exception:  # unresolvable annotations: fall back on the defaults' types
            hints = {}
        try:
            parameters = inspect.signature(source).parameters
        except (TypeError, ValueError):
            continue
        for key, value in table.items():
            if key not in parameters:
                continue
            expected = _accepted_types(hints.get(key), parameters[key])
            if expected and not _is_instance(value, expected):
                names = " or ".join(sorted({_type_name(t) for t in expected}))
                raise InputError(
                    f"{file}: {where}.{key} must be {names}, got {type(value).__name__} {value!r}"
                )


def _type_name(kind: type) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        kind, kind.__name__
    )


def _accepted_types(hint: Any, parameter: inspect.Parameter | None) -> tuple[type, ...]:
    if hint is not None:
        options = typing.get_args(hint) if typing.get_origin(hint) in _UNIONS else (hint,)
        plain = tuple(typing.get_origin(t) or t for t in options if t is not type(None))
        if all(isinstance(t, type) for t in plain) and object not in plain:
            return plain
        return ()
    default = parameter.default if parameter is not None else None
    if default is None or default is inspect.Parameter.empty:
        return ()
    if isinstance(default, bool):
        return (bool,)
    return (float,) if isinstance(default, int | float) else (type(default),)


def _is_instance(value: Any, expected: tuple[type, ...]) -> bool:
    if isinstance(value, bool):
        return bool in expected
    if isinstance(value, int) and float in expected:
        return True
    accepted = tuple(list if t in (tuple, range) else t for t in expected)
    return isinstance(value, accepted)


def _compare(file: Path, raw: Mapping[str, Any]) -> dict[str, Any]:
    compare = {"source": "reference", **_table(file, raw, "compare", _COMPARE_KEYS)}
    if compare["source"] not in COMPARE_SOURCES:
        raise InputError(
            f"{file}: compare.source must be one of {list(COMPARE_SOURCES)}, "
            f"got {compare['source']!r}"
        )
    if compare.get("fallback", COMPARE_FALLBACKS[0]) not in COMPARE_FALLBACKS:
        raise InputError(
            f"{file}: compare.fallback must be one of {list(COMPARE_FALLBACKS)}, "
            f"got {compare['fallback']!r}"
        )
    for key in ("n_particles", "n_realizations", "seed"):
        value = compare.get(key)
        if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
            raise InputError(f"{file}: compare.{key} must be an integer, got {value!r}")
    if "t_max" in compare:
        compare["t_max"] = parse_quantity("compare.t_max", compare["t_max"], {"s": 1.0}, "s")
    return compare


def _merge(parts: list[dict[str, Any]], files: list[Path]) -> Experiment:
    acquisitions = [a for part in parts for a in part["acquisitions"]]
    seen: dict[str, Acquisition] = {}
    for acquisition in acquisitions:
        if acquisition.name in seen:
            raise InputError(
                f"two movies are named '{acquisition.name}' ({seen[acquisition.name].movie} and "
                f"{acquisition.movie}); give each [[movie]] a distinct 'name'"
            )
        seen[acquisition.name] = acquisition
    first = parts[0]
    name = first["name"] if len(parts) == 1 else files[0].parent.name
    return Experiment(
        name=name,
        sources=tuple(f.resolve() for f in files),
        acquisitions=tuple(acquisitions),
        analysis=first["analysis"],
        compare=first["compare"],
        description=first["description"],
        dask=first["dask"],
    )


def with_acquisitions(experiment: Experiment, acquisitions: list[Acquisition]) -> Experiment:
    """Return ``experiment`` with its acquisitions replaced (e.g. a subset)."""
    return replace(experiment, acquisitions=tuple(acquisitions))


# ---------------------------------------------- what [detection] and [segmentation] name


def detection_function() -> Callable[..., Any] | set[str]:
    """What ``[detection]`` may override: tracking.track_movie's keywords, and trackpy.locate's
    (track_movie forwards its ``**detect_options`` there)."""
    try:
        from rollers.tracking import track_movie
    except ImportError:
        return _accept_anything
    names = _Keywords(_keywords(track_movie))
    names.typed.append(track_movie)
    try:
        import trackpy

        names |= _keywords(trackpy.locate)
        names.typed.append(trackpy.locate)
    except ImportError:  # pragma: no cover - trackpy is a dependency
        pass
    return names


class _Keywords(set):
    """Allowed keyword names, with the functions whose signatures give their types."""

    def __init__(self, names=()):
        super().__init__(names)
        self.typed: list[Callable[..., Any]] = []


def segmentation_function() -> Callable[..., Any]:
    """The function whose keywords ``[segmentation]`` overrides (post segmentation)."""
    try:
        from rollers.lattice.segmentation import segment_posts
    except ImportError:
        return _accept_anything
    return segment_posts


def _keywords(function: Callable[..., Any]) -> set[str]:
    parameters = inspect.signature(function).parameters.values()
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return {p.name for p in parameters if p.kind in kinds}


def _accept_anything(**kwargs: Any) -> None:  # pragma: no cover - placeholder signature
    """Stand-in while a package's function is missing: any keyword passes validation."""
