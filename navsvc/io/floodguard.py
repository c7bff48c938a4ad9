"""A flooding sender's frames dropped on their header bytes, before any decode.

Each system id has a budget of frames (a token bucket in receive time: ``codec.flood_rate_hz``
a second for the vehicle, ``codec.flood_other_rate_hz`` for any other system, ``codec.flood_burst_s``
of it at once). A sender within it is not looked at: its frames
go the usual way (decoded, logged, counted). One beyond it is judged a batch of datagrams at a
time on the bytes of each one's header, with numpy, so that a flood costs the socket read and
little more (:mod:`navsvc.io.mmsg` reads the batch; on other links the live loop hands its
datagrams in):

- a timed sensor frame of the vehicle (its IMU and GNSS messages) newer than the last sample the
  decoder took of that message from that component passes: the genuine stream goes on while
  old copies of it are dropped (a reboot's new clock waits for the flood's end);
- any other frame passes while the budget lasts; the rest are dropped unread, counted ``flood``
  (in the summary's rejections) and said once per 5 s of receive time per sender (/log, STATUSTEXT).

Only a datagram that holds one whole frame is judged; anything else goes to the decoder, which
counts what is wrong with it. What is dropped here is not in the log, so the log's replay sees
exactly the frames the live decoder saw.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from . import imurun
from .framing import IFLAG_SIGNED, MAGIC_V1, MAGIC_V2, SIG_LEN

NOTICE_US = 5_000_000  # one notice per sender per 5 s of receive time


def _time_fields() -> dict[int, tuple[int, int]]:
    """Message id -> (its time field's payload offset, us per unit) of the sensor messages the
    decoder maps on a stream's clock: the IMU messages (imurun's table) and GPS_RAW_INT,
    GPS2_RAW, GPS_INPUT (``time_usec`` first on the wire)."""
    out = {int(r[imurun.MSGID]): (int(r[imurun.OFF_TIME]), 1000 if r[imurun.TIME_MS] else 1) for r in imurun.TABLE}
    for name in ("GPS_RAW_INT", "GPS2_RAW", "GPS_INPUT"):
        cls = mavlink2.mavlink_map[getattr(mavlink2, "MAVLINK_MSG_ID_" + name)]
        if cls.ordered_fieldnames[0] != "time_usec" or not cls.unpacker.format.lstrip("<").startswith("Q"):
            raise ImportError(f"navsvc.io.floodguard: {name}'s time_usec is not its first field")
        out[cls.id] = (0, 1)
    return out


TIME_FIELDS = _time_fields()
_BYTES8 = np.arange(8)
_HEAD = 10 + max(off for off, _ in TIME_FIELDS.values()) + 8  # a v2 header and the furthest time field


class FloodGuard:
    """Per-sender frame budgets over one datagram link (see the module's doc).

    Parameters
    ----------
    decoder : navsvc.io.codec.Decoder
        Whose vehicle and last taken sample times decide what passes a flood.
    rate_hz, burst_s : float
        ``codec.flood_rate_hz``, ``codec.flood_burst_s``.
    say : callable(kind, text, rx_us), optional
        Where a flood is told (the service's STATUSTEXT and /log).
    """

    def __init__(self, decoder, rate_hz: float, burst_s: float, say: Callable[[str, str], None] | None = None,
                 other_rate_hz: float | None = None):
        self._dec = decoder
        # frames per us and the bucket's depth: the vehicle's (its sysid, once chosen), then any other's
        rates = (rate_hz, rate_hz if other_rate_hz is None else other_rate_hz)
        self._rates = tuple(r * 1e-6 for r in rates)
        self._bursts = tuple(max(1.0, r * burst_s) for r in rates)
        self._tokens = np.zeros(256)
        self._last_us = np.full(256, -1, np.int64)
        self._dropped = np.zeros(256, np.int64)  # per sender since its last notice
        self._noticed_us = np.full(256, -NOTICE_US - 1, np.int64)
        self._say = say
        self.counts = decoder.counts

    def chunks(self, chunks: list[bytes], rx_us: list[int]) -> tuple[list[bytes], list[int]]:
        """:meth:`admit` on a list of datagrams and their receive times: those kept."""
        n = len(chunks)
        if n == 0:
            return chunks, rx_us
        lens = np.fromiter(map(len, chunks), np.int64, n)
        data = np.zeros((n, _HEAD), np.uint8)  # the header's bytes and the payload's first: all that is read
        for k, c in enumerate(chunks):
            head = c[:_HEAD]
            data[k, :len(head)] = np.frombuffer(head, np.uint8)
        keep = self.admit(data, lens, np.asarray(rx_us, np.int64), n)
        if keep.all():
            return chunks, rx_us
        idx = np.flatnonzero(keep).tolist()
        return [chunks[k] for k in idx], [rx_us[k] for k in idx]

    def admit(self, data: np.ndarray, lens: np.ndarray, rx_us: np.ndarray, n: int) -> np.ndarray:
        """Which of the ``n`` datagrams ``data[k, :lens[k]]`` received at ``rx_us[k]`` (monotonic
        us) go on to the decoder (a bool mask)."""
        keep = np.ones(n, bool)
        d = data[:n]
        b0 = d[:, 0]
        v2 = b0 == MAGIC_V2
        plen = d[:, 1].astype(np.int64)
        flen = np.where(v2, 12 + plen + np.where(d[:, 2] & IFLAG_SIGNED, SIG_LEN, 0), 8 + plen)
        whole = (v2 | (b0 == MAGIC_V1)) & (flen == lens[:n])
        if not whole.any():
            return keep
        sysid = np.where(v2, d[:, 5], d[:, 3]).astype(np.int64)
        senders, counts = np.unique(sysid[whole], return_counts=True)
        now = int(rx_us[n - 1])
        vehicle = self._dec.vehicle[0]
        for s, c in zip(senders.tolist(), counts.tolist()):
            last = int(self._last_us[s])
            other = int(s != vehicle)
            burst = self._bursts[other]
            tokens = burst if last < 0 else min(burst, self._tokens[s] + max(0, now - last) * self._rates[other])
            self._last_us[s] = now
            if c <= tokens:
                self._tokens[s] = tokens - c
                continue
            mine = np.flatnonzero(whole & (sysid == s))
            fresh = self._fresh(d, v2, plen, mine, s)
            budget = np.flatnonzero(~fresh)
            allowed = int(tokens)
            drop = mine[budget[allowed:]]
            self._tokens[s] = max(0.0, tokens - len(budget[:allowed]))
            keep[drop] = False
            self._flood(s, len(drop), now, self._rates[other])
        return keep

    def _fresh(self, d: np.ndarray, v2: np.ndarray, plen: np.ndarray, rows: np.ndarray, sysid: int) -> np.ndarray:
        """Of frames ``rows`` of ``sysid``, those of the vehicle's timed sensor messages stamped
        later than the decoder's last taken sample of their message and component."""
        fresh = np.zeros(len(rows), bool)
        if sysid != self._dec.vehicle[0]:
            return fresh
        r2 = v2[rows]
        msgid = np.where(r2, d[rows, 7].astype(np.int64) | (d[rows, 8].astype(np.int64) << 8)
                         | (d[rows, 9].astype(np.int64) << 16), d[rows, 5])
        compid = np.where(r2, d[rows, 6], d[rows, 4]).astype(np.int64)
        hlen = np.where(r2, 10, 6)
        for m, c in {(int(m), int(c)) for m, c in zip(msgid.tolist(), compid.tolist()) if int(m) in TIME_FIELDS}:
            last = self._dec.last_taken_raw_us(m, sysid, c)
            if last is None:
                continue
            sel = np.flatnonzero((msgid == m) & (compid == c))
            off, scale = TIME_FIELDS[m]
            at = hlen[sel, None] + off + _BYTES8  # the time field's bytes; past the payload (v2's trimmed zeros): 0
            b = d[rows[sel, None], np.minimum(at, d.shape[1] - 1)].astype(np.uint64)
            b[at >= (hlen[sel] + plen[rows[sel]])[:, None]] = 0
            raw = (b << (np.arange(8, dtype=np.uint64) * 8)).sum(axis=1)
            if scale != 1:
                raw = (raw & np.uint64(0xFFFFFFFF)) * np.uint64(scale)
            fresh[sel] = raw > np.uint64(max(last, 0))
        return fresh

    def _flood(self, sysid: int, dropped: int, now: int, rate: float) -> None:
        if not dropped:
            return
        self.counts["flood"] += dropped
        self._dropped[sysid] += dropped
        if now - int(self._noticed_us[sysid]) >= NOTICE_US and self._say is not None:
            self._say(f"flood {sysid}", f"flood: sysid {sysid} over {rate * 1e6:.0f} frames/s, "
                                        f"{int(self._dropped[sysid])} frames dropped unread")
            self._noticed_us[sysid] = now
            self._dropped[sysid] = 0
