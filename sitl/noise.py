"""Random processes of the sensor models: white noise and first-order Gauss-Markov."""

from __future__ import annotations

import math

import numpy as np


def gauss_markov(rng: np.random.Generator, n: int, dim: int, dt: float, sigma: float, tau: float) -> np.ndarray:
    """Stationary first-order Gauss-Markov process, (n, dim), started in its steady state.

    ``x[k+1] = phi x[k] + sigma sqrt(1 - phi^2) w[k]`` with ``phi = exp(-dt / tau)``:
    the exact discretisation of ``x' = -x / tau + sigma sqrt(2 / tau) W(t)``.
    Vectorised by blocks: within a block the recursion is a scaled cumulative sum.
    """
    out = np.zeros((n, dim))
    if sigma <= 0 or n == 0:
        return out
    phi = math.exp(-dt / tau)
    drive = rng.standard_normal((n, dim)) * (sigma * math.sqrt(1.0 - phi * phi))
    drive[0] = rng.standard_normal(dim) * sigma
    # x[k] = phi^k * sum_j phi^-j u[j]; blocks keep phi^-j within a safe range
    block = max(1, min(n, int(20.0 / max(dt / tau, 1e-300))))
    state = np.zeros(dim)
    for s in range(0, n, block):
        u = drive[s:s + block]
        k = np.arange(len(u))[:, None]
        p = phi ** k
        x = p * (state * phi + np.cumsum(u / p, axis=0)) if s else p * np.cumsum(u / p, axis=0)
        out[s:s + block] = x
        state = x[-1]
    return out


def white(rng: np.random.Generator, n: int, dim: int, density: float, dt: float) -> np.ndarray:
    """White noise of spectral density ``density`` (unit/sqrt(Hz)) sampled every ``dt``."""
    if density <= 0:
        return np.zeros((n, dim))
    return rng.standard_normal((n, dim)) * (density / math.sqrt(dt))
