"""The picture with the fitted circles drawn over it, for checking by eye."""

from __future__ import annotations

import os

import numpy as np
from rollers.lattice.segmentation.result import Segmentation

from rollers.core import atomic_output


def plot_overlay(
    image: np.ndarray,
    segmentation: Segmentation,
    path: str | os.PathLike[str] | None = None,
    *,
    ax=None,
    dpi: int = 150,
):
    """The picture with the fitted circles, for checking by eye.

    Posts inside the picture in cyan, posts cut by the border in orange, posts centred
    outside (fitted but not counted) dashed. Written atomically to ``path`` when given.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    height, width = np.asarray(image).shape[:2]
    if ax is None:
        size = 8.0
        fig, ax = plt.subplots(figsize=(size, size * height / width))
    else:
        fig = ax.figure
    ax.imshow(image, cmap="gray", interpolation="nearest")
    radius = segmentation.b_um / segmentation.pixel_size_um
    centres = segmentation.centers_px
    edge = (
        (centres[:, 0] - radius < -0.5)
        | (centres[:, 0] + radius > width - 0.5)
        | (centres[:, 1] - radius < -0.5)
        | (centres[:, 1] + radius > height - 0.5)
    )
    groups = (
        (segmentation.inside & ~edge, "cyan", "solid"),
        (segmentation.inside & edge, "orange", "solid"),
        (~segmentation.inside, "orange", "dashed"),
    )
    for which, colour, style in groups:
        circles = [Circle((x, y), radius) for x, y in centres[which]]
        ax.add_collection(
            PatchCollection(
                circles, facecolor="none", edgecolor=colour, linewidths=0.6, linestyle=style
            )
        )
    ax.plot(centres[:, 0], centres[:, 1], "+", color="red", markersize=2, linewidth=0.5)
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    numbers = segmentation.summary()
    ax.set_title(
        f"{numbers['n_posts']} posts, b = {numbers['b_um']:.2f} um; rho pi b^2 = "
        f"{numbers['rho_pi_b2_count']:.3f} (count), {numbers['rho_pi_b2_covered']:.3f} "
        "(-ln(1-covered))",
        fontsize=8,
    )
    ax.set_axis_off()
    if path is not None:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
        plt.close(fig)
    return fig
