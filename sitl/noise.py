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


class BandStream:
    """A band-limited process ``x``: white rows (columns ``cols`` of ``drive``'s)
    low-passed by ``stages`` first-order stages at ``hz``, rows asked in order as
    :class:`GaussMarkovStream`'s. Its ``order``-th difference over ``dt`` is a band about ``hz``
    (rising as f^(2 order) below it, falling as f^(2 order - 2 stages) above): a vibration's
    displacement whose rate or force (the difference) is the vibration."""

    def __init__(self, drive, cols, n: int, dt: float, hz: float, stages: int):
        tau = 1.0 / (2.0 * math.pi * hz)
        src = _Columns(drive, cols)
        for _ in range(stages):
            src = GaussMarkovStream(src, n, len(cols), dt, 1.0, tau)
        self._src, self.dt, self.hz, self.stages = src, dt, hz, stages
        self._buf, self._start = np.zeros((0, len(cols))), 0  # rows kept from _start on
        self._std: dict[int, float] = {}

    def rows(self, a: int, b: int) -> np.ndarray:
        """Rows ``a - 2`` to ``b`` (two before, for the differences; before the first, the first), any
        ``a`` at or after the last call's; rows past the end of the last call are drawn."""
        end = self._start + len(self._buf)
        if b > end:
            new = self._src.rows(end, b)
            self._buf = np.concatenate([self._buf, new]) if len(self._buf) else new
        lo = a - 2 - self._start
        out = self._buf[max(lo, 0):b - self._start]
        if lo < 0:
            out = np.concatenate([np.repeat(self._buf[:1], -lo, axis=0), out])
        keep = max(a - 2 - self._start, 0)
        self._buf, self._start = self._buf[keep:], self._start + keep
        return out

    def diff_std(self, order: int) -> float:
        """The rms of the process's ``order``-th difference (not over dt; 0: of the process), from its
        stages' impulse response."""
        if order not in self._std:
            self._std[order] = self._impulse_std(order)
        return self._std[order]

    def _impulse_std(self, order: int) -> float:
        phi = math.exp(-2.0 * math.pi * self.hz * self.dt)
        k = np.arange(max(64, int(60.0 / max(1.0 - phi, 1e-9))))
        h1 = math.sqrt(1.0 - phi * phi) * phi ** k
        h = h1.copy()
        for _ in range(self.stages - 1):
            h = np.convolve(h, h1)[:len(k)]
        for _ in range(order):
            h = np.diff(np.concatenate([[0.0], h]))
        return float(np.sqrt(np.sum(h ** 2)))


def band_psd(freqs: np.ndarray, rate_hz: float, hz: float, stages: int, order: int) -> np.ndarray:
    """The shape of a :class:`BandStream`'s ``order``-th difference's spectrum at ``freqs`` (unscaled)."""
    return np.sin(np.pi * freqs / rate_hz) ** (2 * order) / (1.0 + (freqs / hz) ** 2) ** stages


class _Columns:
    def __init__(self, src, cols):
        self.src, self.cols = src, list(cols)

    def rows(self, a: int, b: int) -> np.ndarray:
        return self.src.rows(a, b)[:, self.cols]
