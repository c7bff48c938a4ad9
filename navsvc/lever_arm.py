"""The GNSS antenna's lever arm, where the vehicle does not tell it (or tells it wrong): the
fixes' positions against the INS's as the vehicle turns.

A receiver reports where its antenna is, ``p_imu + C_nb l`` (``l`` the antenna from the IMU,
body FRD); the INS is at the IMU. Over a block of consecutive fixes the GPS's position less the
free INS's (:meth:`navsvc.measurements.InsHistory.free_positions`: its mechanisation alone,
never pulled by a fix, so the arm in use does not enter it) is, to the fixes' noise,

    r_k = C_nb(t_k) l - v_k dtau + a + b (t_k - t_0)

with ``a + b t`` what the free INS drifted by over the block (a straight line: it is a few
seconds long) and ``dtau`` what the latency in use is off by (a fix taken ``dtau`` later than
assumed is ``v dtau`` behind): at constant speed in a turn a latency error looks exactly like a
forward arm, so it is estimated with the arm and only speed changes tell them apart. The
drift line is projected out of each block per axis; the normal equations of ``(l, dtau)`` are
summed over the blocks. Where the vehicle goes straight, ``C_nb`` does not change and nothing
is learnt; the horizontal arm shows in turns (``C_nb l`` turns with the heading), the vertical
one in roll and pitch.

The standard error is the larger of the least squares' own (from the residual's scatter) and
the blocks' (the cluster-robust sandwich over blocks: a receiver's error correlated over
seconds makes the residuals of a block anything but independent). An axis of the arm in use is
refuted, and the estimate taken for it, where its standard error is below ``se_max_m`` and the
estimate is off the arm in use by ``z`` standard errors and ``min_m``: a told arm stays as told,
and an untold one zero, unless the data refutes it. That decision is made once per axis; the
vertical one only where the caller says the vehicle's tilt is not its acceleration
(:data:`navsvc.aiding.gnss.LEVER_VERTICAL`).

The filter corrects the INS's attitude and biases (which the free INS keeps) towards the fixes
as taken with the arm in use, so the sums made with a wrong arm lean towards it (the emitter's
car, 0.39 m to its left: 0.29 m learnt). After each change the sums start anew, made with an arm
nearer the true one, and a decided axis follows them wherever their estimate is off the arm in
use by ``z_follow`` standard errors (below ``se_max_m``), as the fixes' Earth is refined after it
is decided (:mod:`navsvc.fix_earth`).
"""

from __future__ import annotations

import math

import numpy as np

N_PAR = 4  # the arm (3, body FRD) and the latency's error


class LeverArmEstimator:
    """The lever arm's least squares over blocks of consecutive fixes.

    Parameters
    ----------
    block_s : float
        A block is closed, its drift line projected out and its normal equations summed, once it
        spans this long (the free INS's drift must be close to a line over it).
    min_fixes : int
        Fewer fixes in a block ended early (an outage, a restart) and it is dropped.
    min_blocks : int
        Blocks in which the attitude turned by ``min_turn_rad`` before any decision (the
        blocks' standard error needs a few).
    min_turn_rad : float
        The attitude change within a block for it to count as turning.
    se_max_m, z, min_m : float
        An axis is decided where its standard error is below ``se_max_m`` and the estimate is
        off the arm in use by more than ``z`` standard errors and ``min_m`` metres.
    z_follow : float
        A decided axis follows the sums made since the last change where they are off the arm
        in use by more than this many standard errors.
    max_dtau_s : float
        Where the sums put the latency in use off by more than this, the fixes' timing, not the
        antenna, is what they see, and nothing is decided: fixes 3.5 ms later than told (a
        simulated 25 Hz run) pulled the INS's attitude so that the sums found a latency 53 ms
        off and a forward arm of 0.71 +- 0.09 m where there is none; on the emitter's car, 12 ms
        (issue 24 holds the learnt lag to 20 ms).
    """

    __slots__ = ("block_s", "min_fixes", "min_blocks", "min_turn_rad", "se_max_m", "z", "min_m", "z_follow", "max_dtau_s", "_t", "_r", "_c",
                 "_v", "_n", "_b", "_ss", "_rows", "_cc", "_ca", "_aa", "blocks", "turning", "decided")

    def __init__(self, block_s: float = 4.0, min_fixes: int = 5, min_blocks: int = 6, min_turn_rad: float = 0.1,
                 se_max_m: float = 0.15, z: float = 5.0, min_m: float = 0.05, z_follow: float = 2.0,
                 max_dtau_s: float = 0.02):
        self.block_s, self.min_fixes, self.min_blocks, self.min_turn_rad = block_s, min_fixes, min_blocks, min_turn_rad
        self.se_max_m, self.z, self.min_m, self.z_follow, self.max_dtau_s = se_max_m, z, min_m, z_follow, max_dtau_s
        self._t: list[float] = []  # the open block: each fix's time (s from its first) ...
        self._r: list[np.ndarray] = []  # ... the GPS less the free INS since its first (NED m) ...
        self._c: list[np.ndarray] = []  # ... C_nb ...
        self._v: list[np.ndarray] = []  # ... and the velocity (NED m/s)
        self.decided = [False, False, False]  # per body axis: its arm taken from the data
        self._start_sums()

    def _start_sums(self) -> None:
        """The sums empty (at the start, and after the arm in use changed)."""
        self._n = np.zeros((N_PAR, N_PAR))  # the normal equations, summed over blocks
        self._b = np.zeros(N_PAR)
        self._ss = 0.0  # the residuals' sum of squares (drift projected out) and their count less the lines'
        self._rows = 0
        # the blocks' score g = b_k - N_k theta, its outer products summed as far as theta leaves them:
        # sum b b^T, sum b (x) N, sum N (x) N
        self._cc = np.zeros((N_PAR, N_PAR))
        self._ca = np.zeros((N_PAR, N_PAR, N_PAR))
        self._aa = np.zeros((N_PAR, N_PAR, N_PAR, N_PAR))
        self.blocks = 0
        self.turning = 0

    def restart(self) -> None:
        """The next fix starts a new block (the last was not its neighbour: an outage, a reset);
        the open one is closed if it is long enough."""
        self._close()

    def add(self, time_us: int, step: np.ndarray | None, mat_nb: np.ndarray, vel_n) -> None:
        """One fix: the GPS's position step since the last fix less the free INS's over the same
        span (NED m; None: no step, the fix starts a block), and the INS's attitude and velocity
        at its measurement time."""
        if step is None or not self._t:
            self._close()
            self._t.append(time_us * 1e-6)
            self._r.append(np.zeros(3))
        else:
            self._t.append(time_us * 1e-6)
            self._r.append(self._r[-1] + step)
        self._c.append(np.array(mat_nb, dtype=float))
        self._v.append(np.array(vel_n, dtype=float))
        if self._t[-1] - self._t[0] >= self.block_s:
            last = (self._t[-1], self._c[-1], self._v[-1])
            self._close()
            self._t, self._r, self._c, self._v = [last[0]], [np.zeros(3)], [last[1]], [last[2]]

    def _close(self) -> None:
        """The open block, if long enough, into the sums; a new one opened."""
        n = len(self._t)
        if n >= max(self.min_fixes, 3):
            self._sum_block(np.array(self._t), np.array(self._r), np.array(self._c), np.array(self._v))
        self._t, self._r, self._c, self._v = [], [], [], []

    def _sum_block(self, t: np.ndarray, r: np.ndarray, c: np.ndarray, v: np.ndarray) -> None:
        q, _ = np.linalg.qr(np.column_stack([np.ones(len(t)), t - t[0]]))  # the drift line's span
        a_k = np.zeros((N_PAR, N_PAR))
        b_k = np.zeros(N_PAR)
        for i in range(3):  # per NED axis: its rows of C_nb and of -v, its residual; the line taken out
            x = np.column_stack([c[:, i, :], -v[:, i]])
            y = r[:, i]
            x = x - q @ (q.T @ x)
            y = y - q @ (q.T @ y)
            a_k += x.T @ x
            b_k += x.T @ y
            self._ss += float(y @ y)
        self._rows += 3 * (len(t) - 2)
        self._n += a_k
        self._b += b_k
        self._cc += np.outer(b_k, b_k)
        self._ca += b_k[:, None, None] * a_k[None, :, :]
        self._aa += a_k[:, :, None, None] * a_k[None, None, :, :]
        self.blocks += 1
        turned = max(_angle(c[0], ck) for ck in c)
        if turned >= self.min_turn_rad:
            self.turning += 1

    def estimate(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(the arm (3, body FRD, m) and the latency's error (s); their standard errors), or None
        before ``min_blocks`` turning blocks or where the sums do not fix them all."""
        if self.turning < self.min_blocks or self._rows <= N_PAR:
            return None
        try:
            inv = np.linalg.inv(self._n)
        except np.linalg.LinAlgError:
            return None
        theta = inv @ self._b
        sigma2 = max(self._ss - float(theta @ self._b), 0.0) / (self._rows - N_PAR)
        # sum over blocks of g g^T, g = b_k - N_k theta
        an = np.einsum("prqs,r,s->pq", self._aa, theta, theta)
        ca = np.einsum("pqs,s->pq", self._ca, theta)
        meat = self._cc - ca - ca.T + an
        g = self.blocks
        robust = inv @ meat @ inv * (g / max(g - N_PAR, 1))
        var = np.maximum(np.diag(robust), sigma2 * np.diag(inv))
        if not np.all(np.isfinite(var)):
            return None
        return theta, np.sqrt(var)

    def refutes(self, in_use, vertical: bool = True) -> tuple[list[int], list[int], np.ndarray, np.ndarray] | None:
        """The body axes (0 x, 1 y, 2 z; z only where ``vertical``) whose arm in use (``in_use``,
        3) the data refutes (first decided, and decided ones it moves), the first of them alone,
        and the estimate and its standard errors (4: the arm, then the latency's error); None
        where none is. Where any is, the sums start anew (the caller takes the estimate on those
        axes)."""
        est = self.estimate()
        if est is None or abs(est[0][3]) > self.max_dtau_s:
            return None
        theta, se = est
        first = [k for k in range(3 if vertical else 2) if not self.decided[k] and se[k] < self.se_max_m
                 and abs(theta[k] - in_use[k]) > max(self.z * se[k], self.min_m)]
        moved = [k for k in range(3) if self.decided[k] and se[k] < self.se_max_m
                 and abs(theta[k] - in_use[k]) > self.z_follow * se[k]]
        if not first and not moved:
            return None
        for k in first:
            self.decided[k] = True
        self._start_sums()
        return sorted(first + moved), first, theta, se


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation from ``a`` to ``b`` (rad)."""
    return math.acos(min(1.0, max(-1.0, (float(np.trace(a.T @ b)) - 1.0) / 2.0)))
