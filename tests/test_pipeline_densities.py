"""Synthetic movies at three densities around the hard-core localisation threshold.

Below (rho pi b^2 = 0.3), near (0.73 = rho_c pi b^2 with the roller size) and above (1.1)
the threshold: the model of the paper (B l/v0 = 5 plus hard core, rotational diffusion
1.5/s) is simulated, rendered into movies and post pictures, and run through the whole
pipeline. The pipeline must recover rho pi b^2 within 3 %, v0 within 2 %, and an ordering
of alpha that matches the simulation at the same parameters (the movies' own simulated
trajectories, and the matched model of ``rollers compare``).
"""

import json
import math

import pytest
from rollers.simulate.demo import SyntheticSettings, simulate_movie_tracks, write_experiment

from rollers.experiment import load_experiment
from rollers.pipeline.runner import run_experiment

DENSITIES = (0.3, 0.73, 1.1)


@pytest.fixture(scope="module")
def three_densities(tmp_path_factory):
    settings = SyntheticSettings(
        densities=DENSITIES,
        size_px=384,
        n_frames=2800,
        fps=188.0,
        n_rollers=40,
        movie_suffix=".tif",
        seed=7,
    )
    folder = tmp_path_factory.mktemp("densities")
    toml = write_experiment(settings, folder, quiet=True)
    experiment = load_experiment(toml)
    result = run_experiment(
        experiment, folder / "out", compare_source="simulate", progress=False, log=lambda line: None
    )
    truth = json.loads((folder / "truth.json").read_text())
    measured = json.loads(result.summary.read_text())["results"]
    return settings, truth, measured


def _truth_alpha(settings, rho, seed):
    """alpha (and its sd) of the movie's own simulated trajectories, fitted as the
    pipeline fits it (same table the camera saw: cut where rollers wrap around)."""
    from rollers.analysis import analyze_table

    table, _ = simulate_movie_tracks(settings, rho, seed)
    result = analyze_table(table, None, radius=settings.roller_radius_um, b=settings.post_radius_um)
    return result.summary["alpha"], result.summary["alpha_sd"]


@pytest.mark.slow
def test_density_within_3_percent(three_densities):
    _, truth, measured = three_densities
    for movie in truth["movies"]:
        got = measured[movie["name"]]["rho_pi_b2"]["value"]
        assert got == pytest.approx(movie["rho_pi_b2"], rel=0.03), movie["name"]


@pytest.mark.slow
def test_speed_within_2_percent(three_densities):
    _, truth, measured = three_densities
    for movie in truth["movies"]:
        assert measured[movie["name"]]["v0"]["value"] == pytest.approx(movie["v0_um_s"], rel=0.02)


@pytest.mark.slow
def test_alpha_ordering_matches_the_simulation(three_densities):
    settings, truth, measured = three_densities
    names = [m["name"] for m in truth["movies"]]
    alpha = [measured[n]["alpha"]["value"] for n in names]
    model = [measured[n]["alpha_model"]["value"] for n in names]
    fits = [_truth_alpha(settings, m["rho_pi_b2_nominal"], m["seed"]) for m in truth["movies"]]
    simulated = [a for a, _ in fits]
    simulated_sd = [sd for _, sd in fits]
    assert all(math.isfinite(a) for a in alpha + model + simulated)
    # Wherever the simulation orders two densities beyond twice the standard error of its
    # alpha (the mean of 7 windowed fits: sd / sqrt(7)), the movies must order them the
    # same way; and there must be such a pair.
    sem = [sd / math.sqrt(7) for sd in simulated_sd]
    significant = [
        (i, j)
        for i in range(3)
        for j in range(i + 1, 3)
        if abs(simulated[i] - simulated[j]) > 2 * math.hypot(sem[i], sem[j])
    ]
    assert significant, f"simulation alphas {simulated} +- {simulated_sd}: no ordering to test"
    for i, j in significant:
        assert (alpha[i] - alpha[j]) * (simulated[i] - simulated[j]) > 0, (i, j, alpha, simulated)
    assert alpha[0] > alpha[-1]  # subdiffusion deepens with the density
    # The matched model (no noise) is localised at and above the threshold alike: its
    # alphas may tie there, but never rise with the density beyond their errors.
    model_sd = [measured[n]["alpha_model"]["error"] or 0.0 for n in names]
    for k in range(len(model) - 1):
        assert model[k + 1] <= model[k] + 2 * math.hypot(model_sd[k], model_sd[k + 1])
    assert model[0] > model[-1]
