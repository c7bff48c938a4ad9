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


def skip_normals(rng: np.random.Generator, count: int, piece: int = 1 << 20) -> None:
    """Move ``rng`` past ``count`` standard normals (drawn and dropped a piece at a time)."""
    while count > 0:
        k = min(count, piece)
        rng.standard_normal(k)
        count -= k


def fork(rng: np.random.Generator) -> np.random.Generator:
    """A generator at ``rng``'s present state, moving on its own."""
    g = np.random.Generator(type(rng.bit_generator)())
    g.bit_generator.state = rng.bit_generator.state
    return g


class RunNormals:
    """The rows of one ``rng.standard_normal((n, dim))``, read a piece at a time, in order.

    At construction ``rng`` is moved past the draw (as the one big draw would have
    moved it), so what is drawn after comes out as before; the rows themselves come
    from a fork at the draw's start, so a run read in pieces of any size has the same
    numbers as one drawn whole.
    """

    def __init__(self, rng: np.random.Generator, n: int, dim: int):
        self._gen = fork(rng)
        skip_normals(rng, n * dim)
        self.n, self.dim, self._next = n, dim, 0

    def rows(self, a: int, b: int) -> np.ndarray:
        if a != self._next:
            raise ValueError(f"normal rows from {a}: the draw is at {self._next}")
        self._next = b
        return self._gen.standard_normal((b - a, self.dim))


class BlockNormals:
    """Standard normal rows keyed by their index: block ``k`` of ``block`` rows comes from
    ``SeedSequence([*key, k])``, so any piece, of a run of any length, has the same numbers."""

    def __init__(self, key: tuple[int, ...], dim: int, block: int = 4096):
        self.key, self.dim, self.block = tuple(key), dim, block
        self._cached: tuple[int, np.ndarray] = (-1, np.zeros((0, dim)))

    def _block(self, k: int) -> np.ndarray:
        if self._cached[0] != k:
            rng = np.random.default_rng(np.random.SeedSequence([*self.key, k]))
            self._cached = (k, rng.standard_normal((self.block, self.dim)))
        return self._cached[1]

    def rows(self, a: int, b: int) -> np.ndarray:
        out = np.empty((b - a, self.dim))
        i = a
        while i < b:
            k, j = divmod(i, self.block)
            m = min(b - i, self.block - j)
            out[i - a:i - a + m] = self._block(k)[j:j + m]
            i += m
        return out


class GaussMarkovStream:
    """:func:`gauss_markov` a piece at a time, to the last bit, from its driving rows.

    ``drive`` gives the standard normal rows (a :class:`RunNormals` for the legacy
    draw order, a :class:`BlockNormals` for new processes); ``first`` the steady-state
    start (default: the first drive row). The recursion runs in the same blocks and
    the same summation order as :func:`gauss_markov` over the whole run.
    """

    def __init__(self, drive, n: int, dim: int, dt: float, sigma: float, tau: float, first=None):
        self.drive, self.n, self.dim, self.sigma = drive, n, dim, sigma
        self.phi = math.exp(-dt / tau)
        self.q = sigma * math.sqrt(1.0 - self.phi * self.phi)
        self.first = first
        self.block = max(1, min(n, int(20.0 / max(dt / tau, 1e-300))))
        self._state = np.zeros(dim)  # the last value of the block before the present one
        self._sum = np.zeros(dim)  # the running sum of the present block
        self._next = 0

    def rows(self, a: int, b: int) -> np.ndarray:
        if self.sigma <= 0 or a >= b:
            return np.zeros((max(b - a, 0), self.dim))
        if a != self._next:
            raise ValueError(f"Gauss-Markov rows from {a}: the process is at {self._next}")
        self._next = b
        raw = self.drive.rows(a, b)
        u = raw * self.q
        if a == 0:
            u[0] = (self.first if self.first is not None else raw[0]) * self.sigma
        out = np.empty((b - a, self.dim))
        i = a
        while i < b:
            s = i - i % self.block
            k0, k1 = i - s, min(b, s + self.block) - s
            uu = u[i - a:i - a + k1 - k0]
            p = self.phi ** np.arange(k0, k1)[:, None]
            c = np.cumsum(np.concatenate([self._sum[None, :], uu / p]), axis=0)[1:] if k0 else np.cumsum(uu / p, axis=0)
            x = p * (self._state * self.phi + c) if s else p * c
            out[i - a:i - a + k1 - k0] = x
            self._sum = c[-1]
            if k1 == self.block:
                self._state, self._sum = x[-1], np.zeros(self.dim)
            i += k1 - k0
        return out


BAND_STAGES = 3  # first-order low-pass stages of a band-limited floor


class BandFloor:
    """A vibration floor of unit rms per row whose spectrum is a band about ``hz``: the first
    difference of white rows low-passed by BAND_STAGES first-order stages at ``hz`` (rising as f^2
    below it, falling as f^-4 above), so its sum (the angle or velocity it adds) stays bounded. A
    first difference of white rows alone is largest at Nyquist, where a body's vibration (the walk's:
    1.5-10 Hz, 1e4 below at 40 Hz) is not: under stamp jitter its sample-to-sample change integrates
    into a random walk ten times the sensor's.

    ``drive`` gives the standard normal rows (columns ``cols`` of them); rows are asked in order,
    piece after piece, as :class:`GaussMarkovStream`'s.
    """

    def __init__(self, drive, cols, n: int, dt: float, hz: float):
        tau = 1.0 / (2.0 * math.pi * hz)
        src = _Columns(drive, cols)
        for _ in range(BAND_STAGES):
            src = GaussMarkovStream(src, n + 1, len(cols), dt, 1.0, tau)
        self._x, self._prev = src, None
        self.scale = 1.0 / band_floor_std(dt, hz)

    def rows(self, a: int, b: int) -> np.ndarray:
        x = self._x.rows(a, b + 1) if a == 0 else np.concatenate([self._prev, self._x.rows(a + 1, b + 1)])
        self._prev = x[-1:]
        return np.diff(x, axis=0) * self.scale


def band_floor_std(dt: float, hz: float) -> float:
    """The rms of :class:`BandFloor`'s difference before scaling, from its stages' impulse response."""
    phi = math.exp(-2.0 * math.pi * hz * dt)
    k = np.arange(max(64, int(60.0 / max(1.0 - phi, 1e-9))))
    h1 = math.sqrt(1.0 - phi * phi) * phi ** k
    h = h1.copy()
    for _ in range(BAND_STAGES - 1):
        h = np.convolve(h, h1)[:len(k)]
    return float(np.sqrt(np.sum(np.diff(np.concatenate([[0.0], h])) ** 2)))


def band_floor_psd(freqs: np.ndarray, rate_hz: float, hz: float) -> np.ndarray:
    """The shape of :class:`BandFloor`'s spectrum at ``freqs`` (unscaled)."""
    return np.sin(np.pi * freqs / rate_hz) ** 2 / (1.0 + (freqs / hz) ** 2) ** BAND_STAGES


class _Columns:
    def __init__(self, src, cols):
        self.src, self.cols = src, list(cols)

    def rows(self, a: int, b: int) -> np.ndarray:
        return self.src.rows(a, b)[:, self.cols]
