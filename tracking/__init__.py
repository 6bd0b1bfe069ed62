"""Movies and the rollers in them: readers, Crocker-Grier detection, linking.

- :func:`open_movie` reads TIFF stacks (OME-TIFF and ImageJ hyperstacks by their axes),
  folders and glob patterns of PNG/TIFF/BMP/JPEG frames, AVI/MP4 videos, camera files
  (:mod:`tracking.camera`: .cine, .seq, .nd2, .czi through optional extras), arrays and any
  indexable sequence of frames (pims and imageio readers, lists);
- :mod:`tracking.defaults` measures the detection and linking defaults in the movie;
- :func:`locate` / :func:`locate_frames` detect rollers with trackpy's algorithm, either
  through :func:`trackpy.locate` (``engine="trackpy"``) or a fast OpenCV path giving the
  same features (``engine="fast"``), over chunks of frames on several processes;
- :func:`refine_disc` (``locate(..., refine="disc")``) optionally refines trackpy's
  centroids by a blurred-disc fit, nearer the Cramer-Rao bound at low SNR;
- :func:`link_features` links them (trackpy.link) into the trajectory table (trackpy's
  convention: px and frames, the calibration in the metadata);
- :func:`track_movie` does all of it; :func:`annotate_frame` draws one frame's features.
"""

from rollers.tracking.detect import (
    COLUMNS,
    ENGINES,
    TRACKPY_DEFAULTS,
    default_diameter,
    detection_params,
    locate,
    locate_frames,
    suggest_minmass,
)
from rollers.tracking.io import (
    ArrayMovie,
    FolderMovie,
    Movie,
    SequenceMovie,
    TiffMovie,
    VideoMovie,
    natural_key,
    open_movie,
    to_grey,
)
from rollers.tracking.link import default_search_range, expected_step_px, link_features
from rollers.tracking.pipeline import annotate_frame, auto_minmass, track_movie
from rollers.tracking.refine import REFINEMENTS, refine_disc

__all__ = [
    "COLUMNS",
    "ENGINES",
    "REFINEMENTS",
    "TRACKPY_DEFAULTS",
    "ArrayMovie",
    "FolderMovie",
    "Movie",
    "SequenceMovie",
    "TiffMovie",
    "VideoMovie",
    "annotate_frame",
    "auto_minmass",
    "default_diameter",
    "default_search_range",
    "detection_params",
    "expected_step_px",
    "link_features",
    "locate",
    "locate_frames",
    "natural_key",
    "open_movie",
    "refine_disc",
    "suggest_minmass",
    "to_grey",
    "track_movie",
]
