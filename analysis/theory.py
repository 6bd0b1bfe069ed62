"""Exact results for a constant-speed walker with rotational diffusion, no obstacles.

docs/design.md section 3: the reference curves of the tests and the guides of the figures.
Continuous time (speed ``v0``, rotational diffusivity ``D``)::

    MSD(t)  = 2 v0^2 / D^2 (D t - 1 + exp(-D t))
    VACF(t) = exp(-D t)
    alpha(x = D t) = x (1 - e^-x) / (x - 1 + e^-x)

Discrete walk ``x_{k+1} = x_k + a e(theta_k)`` with Gaussian heading steps of variance
``2 D dt`` and ``c = exp(-D dt)``::

    MSD(n)  = a^2 [n (1 + c) / (1 - c) - 2 c (1 - c^n) / (1 - c)^2]
    VACF(n) = c^n
"""

from __future__ import annotations

import numpy as np


def abp_msd(t, v0: float, D: float) -> np.ndarray:
    """Continuous-time MSD of a constant-speed walker with rotational diffusivity ``D``."""
    x = D * np.asarray(t, dtype=np.float64)
    return 2.0 * v0**2 / D**2 * (x + np.expm1(-x))


def abp_vacf(t, D: float) -> np.ndarray:
    """Continuous-time heading autocorrelation ``exp(-D t)``."""
    return np.exp(-D * np.asarray(t, dtype=np.float64))


def abp_alpha(x) -> np.ndarray:
    """Local MSD exponent ``x (1 - e^-x) / (x - 1 + e^-x)`` at reduced time ``x = D t``."""
    x = np.asarray(x, dtype=np.float64)
    return x * -np.expm1(-x) / (x + np.expm1(-x))


def discrete_msd(n, step: float, D: float, dt: float) -> np.ndarray:
    """Exact MSD after ``n`` steps of the discrete constant-speed walk (step length ``step``)."""
    n = np.asarray(n, dtype=np.float64)
    c = np.exp(-D * dt)
    return step**2 * (n * (1 + c) / (1 - c) - 2 * c * (1 - c**n) / (1 - c) ** 2)


def discrete_vacf(n, D: float, dt: float) -> np.ndarray:
    """Exact heading autocorrelation ``c^n`` of the discrete walk, ``c = exp(-D dt)``."""
    return np.exp(-D * dt * np.asarray(n, dtype=np.float64))


def walkers(
    n_walkers: int,
    n_steps: int,
    *,
    step: float,
    D: float,
    dt: float,
    seed: int | np.random.Generator | None = 0,
    start_box: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions ``(x, y)`` and headings, shape (n_walkers, n_steps + 1), of the discrete walk.

    Headings start uniform on the circle; positions start uniform in ``[0, start_box)^2``.
    The step from ``k`` to ``k + 1`` is along ``theta_k``.
    """
    rng = np.random.default_rng(seed)
    theta = np.empty((n_walkers, n_steps + 1))
    theta[:, 0] = rng.uniform(-np.pi, np.pi, n_walkers)
    theta[:, 1:] = rng.normal(0.0, np.sqrt(2 * D * dt), (n_walkers, n_steps))
    np.cumsum(theta, axis=1, out=theta)
    x = np.empty_like(theta)
    y = np.empty_like(theta)
    x[:, 0] = rng.uniform(0, start_box, n_walkers) if start_box else 0.0
    y[:, 0] = rng.uniform(0, start_box, n_walkers) if start_box else 0.0
    x[:, 1:] = step * np.cos(theta[:, :-1])
    y[:, 1:] = step * np.sin(theta[:, :-1])
    np.cumsum(x, axis=1, out=x)
    np.cumsum(y, axis=1, out=y)
    return x, y, theta
