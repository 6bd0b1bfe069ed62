"""Post segmentation on small synthetic pictures (fast); the density grid is in
test_segment_density_grid.py (slow)."""

import cv2
import numpy as np
import pytest
from rollers.lattice.core import load_lattice
from rollers.lattice.segmentation import background_from_frames, flatten_illumination, segment_posts
from rollers.lattice.segmentation.evaluate import segmentation_score as score
from rollers.simulate.post_image import poisson_post_picture as post_picture
from scipy import ndimage

from rollers.cli import main
from rollers.core import InputError
from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM
from rollers.core.reference import POST_RADIUS_UM as B_UM

R_PX = B_UM / PIXEL_UM


@pytest.fixture(scope="module")
def sparse():
    picture = post_picture(0.1, 384, seed=21)
    return picture, segment_posts(picture.image, PIXEL_UM, B_UM)


def test_isolated_posts_found_to_sub_pixel_accuracy(sparse):
    numbers = score(*sparse)
    print(numbers)
    assert numbers["recall"] >= 0.99 and numbers["precision"] >= 0.99
    assert numbers["rms_isolated"] <= 0.15


def test_densities_side_by_side(sparse):
    picture, result = sparse
    numbers = score(picture, result)
    assert result.rho_pi_b2 == pytest.approx(numbers["rho_pi_b2_true"], rel=0.03)
    assert result.rho_pi_b2_covered == pytest.approx(numbers["rho_pi_b2_covered_true"], rel=0.03)
    assert result.rho == pytest.approx(result.lattice.n / result.lattice.area)
    summary = result.summary()
    assert {"rho_pi_b2_count", "rho_pi_b2_covered", "covered_fraction"} <= set(summary)


def test_lattice_is_in_um_with_window_and_edge_flags(sparse, tmp_path):
    picture, result = sparse
    lattice = result.lattice
    assert lattice.length_unit == "um" and lattice.b == B_UM
    assert lattice.window == pytest.approx(picture.window_um)
    radius = B_UM / PIXEL_UM
    x, y = (lattice.centers / PIXEL_UM).T
    cut = (x - radius < -0.5) | (x + radius > 383.5) | (y - radius < -0.5) | (y + radius > 383.5)
    assert lattice.edge.tolist() == cut.tolist() and cut.any()
    save = tmp_path / "lattice.parquet"
    from rollers.lattice.core import save_lattice

    save_lattice(lattice, save)
    back = load_lattice(save)
    np.testing.assert_allclose(back.centers, lattice.centers)
    assert back.edge.tolist() == lattice.edge.tolist()


def test_overlapping_posts_and_fitted_radius():
    picture = post_picture(0.3, 384, seed=22)
    result = segment_posts(picture.image, PIXEL_UM)  # b not given: fitted
    numbers = score(picture, result)
    print(numbers, result.b_um, result.b_spread_um)
    assert result.b_estimated
    # the issue asks for 2%; refitted on the exact model, b comes out within 0.1%
    assert result.b_um == pytest.approx(B_UM, rel=0.005)
    assert 0 < result.b_spread_um < 0.05 * B_UM
    assert numbers["recall"] >= 0.99 and numbers["precision"] >= 0.99
    assert numbers["rms_overlapping"] <= 0.75


@pytest.mark.parametrize("rho_pi_b2", [0.3, 1.1])
def test_bright_posts_found_with_automatic_polarity(rho_pi_b2):
    picture = post_picture(rho_pi_b2, 256, seed=23, mode="fluorescence")
    result = segment_posts(picture.image, PIXEL_UM, B_UM)
    assert result.polarity == "bright"
    numbers = score(picture, result)
    print(numbers)
    assert result.rho_pi_b2_covered == pytest.approx(numbers["rho_pi_b2_covered_true"], rel=0.03)


def test_picture_without_posts_gives_an_empty_lattice():
    picture = post_picture(0.0, 256, seed=24)
    result = segment_posts(picture.image, PIXEL_UM, B_UM)
    assert result.lattice.n == 0 and result.rho == 0.0 and result.rho_pi_b2 == 0.0
    flat = segment_posts(np.full((64, 64), 7.0), PIXEL_UM)
    assert flat.lattice.n == 0 and flat.rho == 0.0


@pytest.mark.parametrize(
    ("args", "kwargs", "message"),
    [
        ((np.zeros((64, 64)), 0.0), {}, "pixel size"),
        ((np.zeros((64, 64)), -1.0), {}, "pixel size"),
        ((np.zeros((64, 64)), 1.0, 40.0), {}, "larger than the image"),
        ((np.zeros(64), 1.0), {}, "2-D"),
        ((np.full((64, 64), np.nan), 1.0), {}, "NaN"),
        ((np.zeros((64, 64)), 1.0), {"polarity": "grey"}, "polarity"),
        ((np.zeros((64, 64)), 1.0), {"exact_rounds": -1}, "exact_rounds"),
    ],
)
def test_bad_inputs_are_clear_errors(args, kwargs, message):
    with pytest.raises(InputError, match=message):
        segment_posts(*args, **kwargs)


def test_background_of_a_movie_removes_moving_rollers():
    picture = post_picture(0.3, 128, seed=25, snr=None)
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(15):
        frame = picture.image.copy()
        for x, y in rng.integers(3, 125, (6, 2)):
            frame[y - 2 : y + 3, x - 2 : x + 3] = 3000.0  # bright rollers, moving
        frames.append(frame)
    median = background_from_frames(frames, "median")
    np.testing.assert_allclose(median, picture.image)
    streamed = background_from_frames(iter(frames), "median", max_frames=9, seed=1)
    assert np.abs(streamed - picture.image).max() < 1e-9
    low = background_from_frames(iter(frames), "min")
    np.testing.assert_allclose(low, picture.image)
    with pytest.raises(InputError, match="no frames"):
        background_from_frames(iter([]), "median")
    with pytest.raises(InputError, match="method"):
        background_from_frames(frames, "mean")


def test_command_writes_lattice_and_overlay(tmp_path, capsys):
    picture = post_picture(0.3, 192, seed=26)
    image_path = tmp_path / "posts.png"
    cv2.imwrite(str(image_path), np.clip(picture.image, 0, 65535).astype(np.uint16))
    output = tmp_path / "out" / "lattice.parquet"
    code = main(
        [
            "lattice",
            str(image_path),
            "--pixel-size",
            "1.15",
            "--post-radius-um",
            "10",
            "-o",
            str(output),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "from the count" in printed and "-ln(1 - covered)" in printed
    lattice = load_lattice(output)
    assert lattice.length_unit == "um" and lattice.n > 20
    assert (tmp_path / "out" / "lattice_overlay.png").stat().st_size > 1000
    assert not list((tmp_path / "out").glob(".*part*"))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--pixel-size", "0"], "pixel-size"),
        (["--pixel-size", "1.15", "--post-radius-um", "500"], "larger than the image"),
    ],
)
def test_command_errors(tmp_path, capsys, extra, message):
    image_path = tmp_path / "posts.png"
    cv2.imwrite(str(image_path), np.zeros((64, 64), np.uint8))
    code = main(["lattice", str(image_path), *extra, "-o", str(tmp_path / "l.parquet")])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "l.parquet").exists()


def test_command_unreadable_file(tmp_path, capsys):
    bad = tmp_path / "broken.png"
    bad.write_text("not an image")
    assert main(["lattice", str(bad), "--pixel-size", "1", "-o", str(tmp_path / "l.parquet")]) == 2
    assert "not a readable image" in capsys.readouterr().err
    missing = tmp_path / "missing.tif"
    output = tmp_path / "m.parquet"
    assert main(["lattice", str(missing), "--pixel-size", "1", "-o", str(output)]) == 2
    assert "missing.tif: no such file or folder" in capsys.readouterr().err
    assert not output.exists()


def test_small_movie_median_posts_are_found_and_an_empty_picture_is_said_so(tmp_path, capsys):
    # issue 14 item 2: the median of a 128^2 synth movie (faint posts, a gradient) was
    # declared postless (0 posts, b = nan, exit 0): the free-space surface was fitted
    # through the posts too; now it holds posts, and a picture without any is said so
    movie = tmp_path / "good.tif"
    synth = ["synth", "-o", str(movie), "--shape", "128", "128", "--frames", "40"]
    synth += ["--rollers", "8", "--pixel-size", "1.15", "--fps", "100", "--seed", "1"]
    assert main([*synth, "--no-progress"]) == 0
    capsys.readouterr()
    output = tmp_path / "lat.parquet"
    assert main(["lattice", str(movie), "--pixel-size", "1.15", "-o", str(output)]) == 0
    printed = capsys.readouterr().out
    n_posts = int(printed.split("posts:")[1].split()[0])
    assert 25 <= n_posts <= 40, printed  # 35 true posts centred in the field
    assert "self-check:" in printed
    noise = tmp_path / "noise.png"
    rng = np.random.default_rng(0)
    cv2.imwrite(str(noise), (100 + 10 * rng.normal(size=(128, 128))).clip(0, 255).astype(np.uint8))
    empty = tmp_path / "empty.parquet"
    assert main(["lattice", str(noise), "--pixel-size", "1.15", "-o", str(empty)]) == 3
    message = capsys.readouterr().err
    assert "no posts found" in message and "two well-separated intensity levels" in message
    assert not empty.exists()


def test_command_reads_a_tiff_movie_through_its_median(tmp_path, capsys):
    import tifffile

    picture = post_picture(0.3, 160, seed=27)
    rng = np.random.default_rng(1)
    frames = np.repeat(picture.image[None], 9, axis=0).astype(np.float32)
    for frame in frames:
        for x, y in rng.integers(3, 157, (8, 2)):
            frame[y - 2 : y + 3, x - 2 : x + 3] = 3000.0  # rollers, in other places each frame
    movie = tmp_path / "movie.tif"
    tifffile.imwrite(movie, frames)
    output = tmp_path / "lattice.json"
    code = main(["lattice", str(movie), "--pixel-size", "1.15", "-o", str(output), "--json"])
    assert code == 0
    import json

    numbers = json.loads(capsys.readouterr().out)
    still = segment_posts(picture.image, PIXEL_UM)
    assert numbers["n_posts"] == still.lattice.n
    assert numbers["b_um"] == pytest.approx(still.b_um, rel=1e-3)


@pytest.mark.parametrize(
    ("rho_pi_b2", "radius_known"), [(0.05, True), (0.05, False), (0.75, False), (1.1, False)]
)
@pytest.mark.parametrize(
    ("mode", "polarity"), [("bright-field", "dark"), ("fluorescence", "bright")]
)
def test_automatic_polarity_from_sparse_to_dense(rho_pi_b2, radius_known, mode, polarity):
    # sparse: isolated posts are the minority class; dense: the posts are the majority and
    # the free space the class whose pockets lose their cusps to an opening (with b fitted
    # too: at rho pi b^2 = 0.05 and 1.1 the old rule picked the wrong class)
    picture = post_picture(rho_pi_b2, 256, seed=31, mode=mode)
    flat = flatten_illumination(picture.image, R_PX if radius_known else None)
    assert flat is not None
    assert flat[1] == polarity


@pytest.mark.parametrize(("rho_pi_b2", "seed"), [(1.1, 32), (1.1, 39), (1.6, 30)])
def test_small_dense_pictures_are_not_taken_for_empty_ones(rho_pi_b2, seed):
    # blurred edges widen both intensity classes of a dense picture: these gave an Otsu
    # separation of 5.6-5.7 spreads, under the old limit of 6 (pure noise gives ~2.3)
    picture = post_picture(rho_pi_b2, 256, seed=seed)
    flat = flatten_illumination(picture.image, R_PX)
    assert flat is not None and flat[1] == "dark"
    assert np.mean(flat[0] > 0.5) == pytest.approx(picture.covered_fraction, abs=0.02)


@pytest.mark.parametrize(("rho_pi_b2", "radius"), [(0.75, 5.0), (1.1, 5.0), (1.1, 3.5)])
def test_small_blurred_posts_are_not_taken_for_an_empty_picture(rho_pi_b2, radius):
    # posts of 3.5-5 px with an erf edge of 1.7 px (another renderer than ours): most
    # pixels are edge pixels, the Otsu classes only 2.7-3.3 spreads apart (noise: ~2.3),
    # and these pictures were declared empty; their classes' cores are 8-11 spreads apart
    import independent_posts as ip

    truth = ip.render("erf-wide", rho_pi_b2, 320, seed=7075, radius=radius)
    flat = flatten_illumination(truth.image, radius)
    assert flat is not None and flat[1] == "dark"
    assert np.mean(flat[0] > 0.5) == pytest.approx(truth.covered_fraction, abs=0.03)


def _noise_picture(kind: str, size: int) -> np.ndarray:
    rng = np.random.default_rng(size)
    image = 100 + 10 * rng.normal(size=(size, size))
    if kind == "gradient":
        y, x = np.mgrid[:size, :size] / size
        image *= (1 + 0.6 * x) * (1 - 0.35 * ((x - 0.5) ** 2 + (y - 0.5) ** 2))
    elif kind == "blurred":  # correlated noise, as an interpolating camera or viewer gives
        image = 100 + ndimage.gaussian_filter(10 * rng.normal(size=(size, size)), 1.5)
    elif kind.startswith("jpeg"):
        quality = int(kind[4:])
        encoded = cv2.imencode(
            ".jpg", image.clip(0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, quality]
        )[1]
        image = cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE).astype(np.float64)
    return image


@pytest.mark.parametrize("size", [128, 512])
@pytest.mark.parametrize("kind", ["white", "gradient", "blurred", "jpeg80", "jpeg30"])
def test_noise_holds_no_two_levels(kind, size):
    # the cores of the Otsu classes of noise are 3.4-4.2 spreads apart (posts: >= 8)
    from rollers.lattice.segmentation.flatten import CORE_LEVELS_RATIO, _core_levels

    image = _noise_picture(kind, size)
    assert flatten_illumination(image) is None
    smooth = ndimage.gaussian_filter(image, 1.0)
    assert (
        _core_levels(smooth / smooth.mean(), float(np.median(smooth / smooth.mean())))
        < CORE_LEVELS_RATIO
    )


def test_profile_bins_with_few_pixels_borrow_their_neighbours():
    from rollers.lattice.segmentation.profile import MIN_PIXELS_PER_BIN, _filled_window

    # bins 0..9; bin 5 holds 10 pixels of one post, its neighbours 15 each of other posts
    counts = np.array([100, 0, 0, 15, 15, 10, 15, 15, 0, 100])
    edges = np.concatenate([[0], np.cumsum(counts)])
    owners = np.concatenate([np.full(c, b) for b, c in enumerate(counts)])
    assert MIN_PIXELS_PER_BIN == 40
    assert _filled_window(edges, owners, 0) == (0, 1)  # full: alone
    assert _filled_window(edges, owners, 5) == (3, 8)  # 70 pixels of 5 posts
    assert _filled_window(edges, owners, 5, widen=0) == (5, 5)  # not widened: none
    one_post = np.zeros_like(owners)  # the same pixels, all of one post: no profile there
    assert _filled_window(edges, one_post, 5) == (5, 5)


@pytest.mark.parametrize("radius", [5.0, 8.7, 16.0])
@pytest.mark.parametrize("rho_pi_b2", [0.3, 1.1])
def test_boolean_model_radius_of_a_union_of_discs(radius, rho_pi_b2):
    from rollers.lattice.segmentation.flatten import boolean_model_radius

    size = int(60 * radius)
    rng = np.random.default_rng(int(10 * radius + 100 * rho_pi_b2))
    n = rng.poisson(rho_pi_b2 * (size + 2 * radius) ** 2 / (np.pi * radius**2))
    centres = rng.uniform(-radius, size + radius, (n, 2))
    rows, cols = np.mgrid[:size, :size] + 0.5
    mask = np.zeros((size, size), bool)
    for x, y in centres:  # the union of the discs, sampled at pixel centres
        i0, i1 = max(0, int(y - radius)), min(size, int(y + radius) + 2)
        j0, j1 = max(0, int(x - radius)), min(size, int(x + radius) + 2)
        inside = (cols[i0:i1, j0:j1] - x) ** 2 + (rows[i0:i1, j0:j1] - y) ** 2 < radius**2
        mask[i0:i1, j0:j1] |= inside
    assert boolean_model_radius(mask) == pytest.approx(radius, rel=0.08)


def test_small_dense_posts_radius_and_polarity_without_b():
    # posts of R = 5 px at rho pi b^2 = 0.75 (independent renderer), b not given: the
    # distance peaks guessed R = 2.5 px and the polarity took the free space for posts
    import independent_posts as ip
    from rollers.lattice.segmentation.flatten import gaussian_blur, radius_guess

    truth = ip.render("gaussian-blur", 0.75, 320, seed=7125, radius=5.0)
    flat = flatten_illumination(truth.image, None)
    assert flat is not None and flat[1] == "dark"
    assert radius_guess(gaussian_blur(flat[0], 0.7) > 0.5) == pytest.approx(5.0, rel=0.1)
    result = segment_posts(truth.image, ip.PIXEL_UM, progress=False)
    assert result.b_um / ip.PIXEL_UM == pytest.approx(5.0, rel=0.03)
    assert ip.score(truth, result)["precision"] >= 0.98
