"""Segmentation of post pictures: every post of a picture of the lattice, with sub-pixel
centres, and the densities they give.

One concept per module, in the order of the pipeline (:func:`segment_posts`):

- :mod:`.flatten`: illumination flattening to a coverage map, polarity, "does it hold posts";
- :mod:`.seeds`: gradient-directed circle Hough seeds;
- :mod:`.fast_kernels` and :mod:`.fast_fit`: the fast soft disc-union model and its rounds;
- :mod:`.exact_model` and :mod:`.exact_stage`: the exact picture model and the decisions
  taken on it (close pairs, buried posts, removals);
- :mod:`.hidden`: the count correction for posts no picture shows;
- :mod:`.result`: the :class:`Segmentation` value; :mod:`.background`: the still background
  of a movie; :mod:`.overlay`: the check by eye.
"""

from rollers.lattice.segmentation.background import background_from_frames
from rollers.lattice.segmentation.flatten import flatten_illumination
from rollers.lattice.segmentation.hidden import corrected_rho_pi_b2, hidden_fraction
from rollers.lattice.segmentation.overlay import plot_overlay
from rollers.lattice.segmentation.result import Segmentation
from rollers.lattice.segmentation.seeds import hough_seeds
from rollers.lattice.segmentation.segment import segment_posts

__all__ = [
    "Segmentation",
    "background_from_frames",
    "corrected_rho_pi_b2",
    "flatten_illumination",
    "hidden_fraction",
    "hough_seeds",
    "plot_overlay",
    "segment_posts",
]
