"""ArduPilot DataFlash logs (``.BIN``) as navsvc samples on one timeline.

pymavlink's ``DFReader_binary`` indexes the file (the formats and where every
record starts); each message type navsvc uses is then decoded at once with
numpy, applying the same format-character scale factors as DFReader
(``c``/``C``/``e``/``E`` centi-units, ``L`` 1e-7 degrees). Record by record,
DFReader takes about 25 us per record (0.66 s for the 26,831 records navsvc
reads of a 196 s flight); opening that log this way takes about 80 ms.

What becomes what (time is ``TimeUS``, microseconds since the autopilot booted):

- ``IMU`` -> :class:`ImuSample` (one instance): ``GyrX..Z`` rad/s, ``AccX..Z`` m/s^2, FRD;
- ``GPS`` (+ ``GPA`` accuracies) -> :class:`GnssFix`: ``Lat``/``Lng`` deg, ``Alt`` m
  AMSL, ``Spd`` m/s along ``GCrs`` deg, ``VZ`` m/s down; ``HAcc``/``VAcc`` m, ``SAcc`` m/s;
- ``SIM`` (+ ``SIM2`` velocities) -> :class:`TruthSample`;
- ``XKF1`` (one EKF3 core; ``NKF1`` for EKF2) about the ``ORGN`` origin, and ``POS`` ->
  :class:`ReferenceSample` (``source`` is the message name);
- ``XKF4`` (``NKF4``) of that core -> ``DataflashLog.ekf_nis``: the EKF's own GPS NIS per dof.

The GPS position in a log is the receiver's solution when it arrived: it lags
the truth by the receiver's latency (200 ms in ArduPilot's SITL). The importer
keeps the log's timing; compensating latency is the filter's job.
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import param
from ..earth import lla_to_ned_array
from ..errors import InputError
from ..types import GnssFix, ImuSample, ReferenceSample, TruthSample
from . import vehicleparams
from .tables import TableImporter, plausible_times

# numpy layout of each DataFlash format character (pymavlink DFReader.FORMAT_TO_STRUCT)
_DTYPE = {"a": ("<i2", (32,)), "b": "i1", "B": "u1", "g": "<f2", "h": "<i2", "H": "<u2", "i": "<i4",
          "I": "<u4", "f": "<f4", "n": "S4", "N": "S16", "Z": "S64", "c": "<i2", "C": "<u2", "e": "<i4",
          "E": "<u4", "L": "<i4", "d": "<f8", "M": "i1", "q": "<i8", "Q": "<u8"}
# divisors rather than multipliers, as DFReader does, so both give the same doubles
_DIVISOR = {"c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0, "L": 1e7}

# the firmware's name at the start of its first MSG ("ArduCopter V4.1.0-dev (0b517cfc)")
_VEHICLE_OF_FIRMWARE = (("ArduCopter", "multirotor"), ("ArduPlane", "plane"), ("ArduRover", "car"),
                        ("Rover", "car"))

EKF_TYPES = ("XKF1", "NKF1")  # EKF3, and EKF2 (the default before ArduPilot 4.1): the same fields
# their innovation test ratios: the GPS velocity's (SV), horizontal position's (SP) and height's (SH)
EKF_RATIO_TYPES = ("XKF4", "NKF4")
USED_TYPES = ("IMU", "MAG", "GPS", "GPA", "SIM", "SIM2", *EKF_TYPES, *EKF_RATIO_TYPES, "ORGN", "POS", "PARM")
_INSTANCE_FIELD = {"IMU": "I", "MAG": "I", "GPS": "I", "GPA": "I", "XKF1": "C", "NKF1": "C", "XKF4": "C", "NKF4": "C"}
# test ratio field -> (what it tests, the gate parameter after the EK3_/EK2_ prefix, its dof as fused)
_RATIO_STEP = 0.01  # the logged root's resolution
_RATIO_FIELDS = {"SP": ("pos_ne", "POS_I_GATE", 2), "SH": ("pos_d", "HGT_I_GATE", 1), "SV": ("vel", "VEL_I_GATE", 3)}
_HEAD = (0xA3, 0x95)
_FMT_TYPE = 0x80

# ArduPilot's flat-Earth Location::offset: metres per 1e-7 degree on its spherical Earth
_LOCATION_SCALING_FACTOR = 0.011131884502145034
_GPS_WEEK_US = 604_800_000_000
_GPS_EPOCH = datetime.datetime(1980, 1, 6, tzinfo=datetime.timezone.utc)
_GPS_UTC_LEAP_S = 18  # GPS - UTC since 2017-01-01
_RANK = {ImuSample: 0, GnssFix: 1, TruthSample: 2}  # order of samples at the same time_us


@dataclass(frozen=True, slots=True)
class DataflashConfig:
    """Which instances of a DataFlash log to use."""

    imu_instance: int = param(-1, lo=-1, hi=15, doc="IMU instance; -1: the lowest the log has")
    imu_lanes: int = param(3, lo=1, hi=3, doc="IMU instances given: the chosen one, then the others in order "
                                              "(the filter's lanes, filter.lanes); 1: the chosen one only")
    gps_instance: int = param(-1, lo=-1, hi=15, doc="GPS instance; -1: the lowest the log has")
    mag_instance: int = param(-1, lo=-1, hi=15, doc="compass (MAG) instance; -1: the lowest the log has")
    mag_max_age_us: int = param(150_000, unit="us", lo=0, hi=2_000_000,
                                doc="an IMU sample carries the latest MAG record at most this old")
    ekf_core: int = param(0, lo=0, hi=15, doc="EKF core whose XKF1 (NKF1) is the reference, and whose XKF4 (NKF4) "
                                                 "test ratios give its NIS")
    gpa_match_us: int = param(100_000, unit="us", lo=0, hi=1_000_000,
                              doc="largest time between a GPS record and the GPA giving its accuracies")


@dataclass(frozen=True, slots=True)
class ImportReport:
    """What an import used and what it skipped, and why."""

    path: str
    start_us: int | None  # first and last time_us of the samples
    end_us: int | None
    used: dict  # message type -> records that became samples or references
    dropped: dict  # reason -> records of used types that did not
    skipped: dict  # message type the importer does not read -> records in the log
    missing: tuple  # types the importer reads that the log does not have
    instances: dict  # message type -> instances present
    chosen: dict  # message type -> instance used
    origin: tuple | None  # EKF origin from ORGN: lat rad, lon rad, alt m
    gps_epoch_us: int | None  # GPS time (us since 1980-01-06) at time_us 0, from GWk/GMS
    truncated_bytes: int  # bytes at the end of the file that make no whole record
    garbage_bytes: int  # bytes between records that frame none (damage)
    notes: tuple  # one line per thing a user should know

    @property
    def start_date(self) -> str | None:
        """The UTC date (``YYYY-MM-DD``) the samples start on, from the GPS time; None without one."""
        if self.gps_epoch_us is None or self.start_us is None:
            return None
        return f"{_utc(self.gps_epoch_us + self.start_us):%Y-%m-%d}"

    def summary(self) -> str:
        """A few human-readable lines."""
        dur = "" if self.start_us is None else f", {(self.end_us - self.start_us) / 1e6:.1f} s"
        lines = [f"{self.path}{dur}"]
        used = ", ".join(f"{k} {v}" for k, v in self.used.items())
        lines.append(f"  used: {used or 'nothing'}")
        if self.chosen:
            lines.append("  instances: " + ", ".join(
                f"{k} {self.chosen[k]} of {list(self.instances.get(k, ()))}" for k in self.chosen))
        if self.dropped:
            lines.append("  dropped: " + ", ".join(f"{v} {k}" for k, v in self.dropped.items()))
        if self.missing:
            lines.append("  missing: " + ", ".join(self.missing))
        if self.skipped:
            lines.append(f"  not read by navsvc: {sum(self.skipped.values())} records of {len(self.skipped)} "
                         f"types: " + ", ".join(sorted(self.skipped)))
        if self.truncated_bytes:
            lines.append(f"  end: the last {self.truncated_bytes} bytes are a record cut short: ignored")
        if self.gps_epoch_us is not None and self.start_us is not None:
            lines.append(f"  starts {_utc(self.gps_epoch_us + self.start_us):%Y-%m-%d %H:%M:%S} UTC (GPS time)")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _utc(gps_us: int) -> datetime.datetime:
    return _GPS_EPOCH + datetime.timedelta(microseconds=gps_us - _GPS_UTC_LEAP_S * 1_000_000)


class DataflashLog:
    """An imported DataFlash log: typed samples, references and the import report.

    Build it with :func:`open_dataflash`.
    """

    def __init__(self, imu: dict | None, gnss: dict | None, truth: dict | None,
                 references: list[ReferenceSample], report: ImportReport, params: dict[str, float],
                 other_imus: list[dict] = (), vehicle: str | None = None, ekf_nis: dict | None = None):
        self._imu, self._gnss, self._truth = imu, gnss, truth
        self.ekf_nis = ekf_nis  # the autopilot EKF's own GPS NIS per dof (see _Importer.ekf_nis), None if not logged
        self.vehicle = vehicle  # filter.vehicle of the firmware that wrote the log, None if unknown
        self._all_imu = _merged([imu, *other_imus]) if other_imus else imu
        self._references = references
        self.report = report
        self.params = params  # the autopilot's parameters (PARM), last value of each

    @property
    def declination_rad(self) -> float | None:
        """The autopilot's magnetic declination (``COMPASS_DEC``), if the log has it."""
        return vehicleparams.declination_rad(self.params)

    @property
    def gps_latency_s(self) -> float | None:
        """How late the GPS solution is when logged, from the log's parameters, if they say
        (see :func:`navsvc.io.vehicleparams.gps_latency_s`)."""
        return vehicleparams.gps_latency_s(self.params)

    @property
    def imu_rate_hz(self) -> float | None:
        """The median rate of the IMU instance used, or None without IMU samples."""
        if self._imu is None or len(self._imu["time_us"]) < 2:
            return None
        return 1e6 / float(np.median(np.diff(self._imu["time_us"])))

    @property
    def gps_error_free(self) -> bool:
        """A simulator's GPS with neither noise nor glitches (``SIM_GPS_NOISE`` 0): only its lag."""
        return vehicleparams.gps_error_free(self.params)

    def filter_settings(self) -> dict[str, object]:
        """Filter configuration the log itself tells (``--set`` keys of the filter section):
        its parameters and IMU rate through the table a live vehicle's go through
        (:func:`navsvc.io.vehicleparams.filter_settings`), and the vehicle's kind."""
        return vehicleparams.filter_settings(self.params, self.imu_rate_hz, self.vehicle)

    def samples(self, lanes: bool = False) -> Iterator[ImuSample | GnssFix | TruthSample]:
        """IMU, GNSS and truth samples in time order (IMU first at equal times). The chosen IMU
        instance's alone, or with ``lanes`` the others' too (``imu_lanes``), told apart by their
        ``sensor_id``: for a :class:`~navsvc.service.Pipeline`, which navigates each in a lane of
        its own (a single Navigator fed two IMUs would take them for one)."""
        parts = [(ImuSample, self._all_imu if lanes else self._imu, _imu_sample), (GnssFix, self._gnss, _gnss_fix),
                 (TruthSample, self._truth, _truth_sample)]
        parts = [p for p in parts if p[1] is not None]
        if not parts:
            return
        times = np.concatenate([p[1]["time_us"] for p in parts])
        kind = np.concatenate([np.full(len(p[1]["time_us"]), _RANK[p[0]]) for p in parts])
        index = np.concatenate([np.arange(len(p[1]["time_us"])) for p in parts])
        makers = {_RANK[p[0]]: (p[1], p[2]) for p in parts}
        for i in np.lexsort((kind, times)):
            cols, make = makers[int(kind[i])]
            yield make(cols, int(index[i]))

    def references(self, source: str | None = None) -> list[ReferenceSample]:
        """The log's reference solutions in time order, all or those of one ``source``."""
        return [r for r in self._references if source is None or r.source == source]


def open_dataflash(path: str | Path, config: DataflashConfig | None = None) -> DataflashLog:
    """Import an ArduPilot DataFlash ``.BIN`` log.

    Raises
    ------
    InputError
        The file cannot be read as a DataFlash log, or has neither IMU nor GPS records.
    """
    cfg = config or DataflashConfig()
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(3)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head != bytes((*_HEAD, _FMT_TYPE)):
        # checked here: DFReader would print a line for every byte of a file that is not a log
        raise InputError(f"{path}: not a DataFlash log (it does not start with a FMT record)")
    try:
        with _quiet():
            reader = _index(path)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except Exception as exc:  # DFReader raises bare Exceptions on malformed formats
        raise InputError(f"{path}: not a readable DataFlash log ({exc})") from exc
    try:
        with _quiet(), np.errstate(all="ignore"):  # damaged values are checked and counted, not warned
            return _Importer(path, reader, cfg).run()
    finally:
        reader.close()


def _index(path: Path):
    """DFReader's index of the file (formats, offsets of every record), without its clock.

    navsvc keeps ``TimeUS``; DFReader's search for a wall-clock time base would
    be half the cost of opening a log.
    """
    from pymavlink import DFReader

    class _IndexOnly(DFReader.DFReader_binary):
        def init_clock(self):
            self.clock = None

    return _IndexOnly(str(path))


@contextlib.contextmanager
def _quiet():
    """Silence file descriptor 2 and Python's stdout and stderr: pymavlink's C indexer prints a
    line per bad byte of a damaged log, and its record parser a line per record it cannot parse.

    The damage is measured from the index instead (``ImportReport.garbage_bytes``).
    """
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null), contextlib.redirect_stderr(null):
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class _Importer(TableImporter):
    def __init__(self, path: Path, reader, cfg: DataflashConfig):
        super().__init__()
        self.path, self.cfg = path, cfg
        self.formats = {f.name: f for f in reader.formats.values()}
        self.offsets = {f.name: np.asarray(reader.offsets[f.type], dtype=np.int64)
                        for f in reader.formats.values() if f.name != "FMT" and len(reader.offsets[f.type])}
        self.data = np.fromfile(path, dtype=np.uint8)  # a copy: DFReader's mmap must close cleanly
        self.other_imus: list[dict] = []  # the IMU instances not chosen, for the filter's lanes
        starts, lens = [], []
        for f in reader.formats.values():
            o = np.asarray(reader.offsets[f.type], dtype=np.int64)
            o = o[o + f.len <= len(self.data)]
            starts.append(o)
            lens.append(np.full(len(o), f.len))
        starts, lens = np.concatenate(starts), np.concatenate(lens)
        order = np.argsort(starts)
        ends = starts[order] + lens[order]
        self.end_of_records = int(ends[-1]) if len(ends) else 0
        gaps = starts[order][1:] - ends[:-1]
        self.garbage = (int(gaps[gaps > 0].sum()), int((gaps > 0).sum()))
        if self.garbage[0]:
            self.notes.append(f"{self.garbage[0]} bytes in {self.garbage[1]} places frame no record: "
                              "skipped (a damaged log)")

    def run(self) -> DataflashLog:
        tables = {name: self.table(name) for name in USED_TYPES if name in self.offsets}
        tables = {k: v for k, v in tables.items() if v is not None}
        if "IMU" not in tables and "GPS" not in tables:
            raise InputError(f"{self.path}: no IMU or GPS records: not a vehicle log navsvc can use")
        imu = self.imu(tables.get("IMU"), tables.get("MAG"))
        gnss = self.gnss(tables.get("GPS"), tables.get("GPA"))
        truth = self.truth(tables.get("SIM"), tables.get("SIM2"))
        origin = self.origin(tables.get("ORGN"))
        refs = [r for name in EKF_TYPES for r in self.ekf(name, tables.get(name), tables.get("ORGN"))]
        refs += self.pos(tables.get("POS"))
        refs.sort(key=lambda r: r.time_us)
        times = [c["time_us"] for c in (imu, gnss, truth) if c is not None and len(c["time_us"])]
        start = int(min(t[0] for t in times)) if times else None
        end = int(max(t[-1] for t in times)) if times else None
        skipped = {n: len(o) for n, o in sorted(self.offsets.items()) if n not in USED_TYPES}
        missing = tuple(n for n in USED_TYPES if n not in tables and n not in EKF_TYPES + EKF_RATIO_TYPES)
        if not any(n in tables for n in EKF_TYPES):
            missing += ("/".join(EKF_TYPES),)
        report = ImportReport(
            path=str(self.path), start_us=start, end_us=end, used=self.used, dropped=self.dropped,
            skipped=skipped, missing=missing, instances=self.instances, chosen=self.chosen,
            origin=origin, gps_epoch_us=self.gps_epoch(tables.get("GPS")),
            truncated_bytes=int(len(self.data) - self.end_of_records), garbage_bytes=self.garbage[0],
            notes=tuple(self.notes))
        params = self.params(tables.get("PARM"))
        nis = next((n for n in (self.ekf_nis(name, tables.get(name), params) for name in EKF_RATIO_TYPES) if n), None)
        return DataflashLog(imu, gnss, truth, refs, report, params, self.other_imus, self.vehicle(params), nis)

    def vehicle(self, params: dict[str, float]) -> str | None:
        """``filter.vehicle`` of the firmware the log's first ``MSG`` names (ArduCopter,
        ArduPlane, ArduRover), or None: a Rover that is a boat (``FRAME_CLASS`` 2) skids, and
        ArduSub or a tracker is none of the kinds."""
        msgs = self.table("MSG") if "MSG" in self.offsets else None
        if not msgs or "Message" not in msgs:
            return None
        for raw in msgs["Message"][:20]:
            text = bytes(raw).split(b"\0", 1)[0].decode("ascii", "replace")
            for firmware, kind in _VEHICLE_OF_FIRMWARE:
                if text.startswith(firmware):
                    return None if kind == "car" and params.get("FRAME_CLASS") == 2 else kind
        return None

    # -- decoding ---------------------------------------------------------------------------

    def table(self, name: str) -> dict[str, np.ndarray] | None:
        """Every whole record of one message type, a column per field, DFReader's units."""
        fmt = self.formats[name]
        offs = self.offsets[name]
        whole = offs + fmt.len <= len(self.data)
        if not whole.all():
            self.dropped[f"{name} cut by the end of the file"] = int((~whole).sum())
        offs = offs[whole]
        offs = offs[(self.data[offs] == _HEAD[0]) & (self.data[offs + 1] == _HEAD[1])]
        try:
            dtype = np.dtype({"names": fmt.columns, "formats": [_DTYPE[c] for c in fmt.format]})
        except (KeyError, ValueError) as exc:
            self.notes.append(f"{name}: format {fmt.format!r} not understood ({exc}): skipped")
            return None
        if dtype.itemsize != fmt.len - 3:
            self.notes.append(f"{name}: format {fmt.format!r} does not fill its {fmt.len} bytes: skipped")
            return None
        rec = self.data[offs[:, None] + 3 + np.arange(dtype.itemsize)].view(dtype).reshape(-1)
        cols = {}
        for col, ch in zip(fmt.columns, fmt.format):
            v = rec[col]
            if ch in _DIVISOR:
                v = v / _DIVISOR[ch]
            elif ch in "fdg":
                v = v.astype(np.float64)
            cols[col] = v
        if "TimeUS" in cols:
            raw = cols["TimeUS"]
        elif "TimeMS" in cols:
            raw = cols["TimeMS"].astype(np.float64) * 1000
            self.notes.append(f"{name}: no TimeUS, timed by TimeMS (ms since boot)")
        else:
            self.notes.append(f"{name}: no TimeUS or TimeMS field: skipped")
            return None
        if len(raw):  # about the type's median time: one flipped bit moves a record, not a median
            cols = self.keep(name, cols, plausible_times(raw, float(np.median(raw))),
                             "with a time far from the log's (damage)")
            raw = cols["TimeUS"] if "TimeUS" in cols else cols["TimeMS"].astype(np.float64) * 1000
        cols["time_us"] = np.asarray(raw).astype(np.int64)
        order = np.argsort(cols["time_us"], kind="stable")
        if np.any(order != np.arange(len(order))):
            self.notes.append(f"{name}: records out of time order (several boots in one file?): sorted")
            cols = {k: v[order] for k, v in cols.items()}
        return cols

    def select(self, name: str, cols: dict, wanted: int) -> dict | None:
        """The records of one instance (``wanted`` -1: the lowest present)."""
        field = _INSTANCE_FIELD[name]
        if field not in cols:
            return cols
        inst = self.choose(name, tuple(int(i) for i in np.unique(cols[field])), wanted)
        if inst is None:
            return None
        return self.keep(name, cols, cols[field] == inst, "of other instances")

    # -- message types ----------------------------------------------------------------------

    def params(self, t: dict | None) -> dict[str, float]:
        if t is None:
            return {}
        self.used["PARM"] = len(t["time_us"])
        return {n.decode("ascii", "replace"): float(v) for n, v in zip(t["Name"], t["Value"])}

    def imu(self, t: dict | None, mag: dict | None) -> dict | None:
        if t is None:
            self.notes.append("no IMU records: no inertial samples")
            return None
        raw, t = t, self.select("IMU", t, self.cfg.imu_instance)
        if t is None:
            return None
        mag = self.mag_table(mag)
        for inst in self.instances.get("IMU", ()):
            if inst != self.chosen["IMU"] and len(self.other_imus) < self.cfg.imu_lanes - 1:
                keep = raw["I"] == inst
                self.dropped["IMU of other instances"] -= int(keep.sum())
                self.other_imus.append(self.clean_imu({k: v[keep] for k, v in raw.items()}, mag))
        if not self.dropped.get("IMU of other instances", 1):
            del self.dropped["IMU of other instances"]
        return self.clean_imu(t, mag)

    def clean_imu(self, t: dict, mag: dict | None) -> dict:
        """One instance's records without those flagged, not finite or repeating a time."""
        if "GH" in t and "AH" in t:
            t = self.keep("IMU", t, (t["GH"] != 0) & (t["AH"] != 0), "flagged unhealthy")
        vals = np.stack([t[c] for c in ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")], axis=1)
        t = self.keep("IMU", t, np.isfinite(vals).all(axis=1), "not finite")
        t = self.one_per_time("IMU", t)
        self.used["IMU"] = self.used.get("IMU", 0) + len(t["time_us"])
        t["mag"] = self.mag_at(mag, t["time_us"])
        return t

    def mag_table(self, t: dict | None) -> dict | None:
        """The compass instance used, its healthy records (None: none)."""
        if t is None:
            self.notes.append("no MAG records: IMU samples carry no magnetic field")
            return None
        t = self.select("MAG", t, self.cfg.mag_instance)
        if t is None:
            return None
        if "Health" in t:
            t = self.keep("MAG", t, t["Health"] != 0, "flagged unhealthy")
        return t if len(t["time_us"]) else None

    def mag_at(self, t: dict | None, times: np.ndarray) -> np.ndarray:
        """The field (gauss, FRD) of the latest compass record at each IMU time; NaN where none is fresh.

        ``MagX..Z`` are logged in milligauss, corrected and rotated into the body frame.
        """
        out = np.full((len(times), 3), np.nan)
        if t is None:
            return out
        j = np.searchsorted(t["time_us"], times, side="right") - 1
        fresh = (j >= 0) & (times - t["time_us"][np.maximum(j, 0)] <= self.cfg.mag_max_age_us)
        field = np.stack([t[c] for c in ("MagX", "MagY", "MagZ")], axis=1) / 1000.0
        out[fresh] = field[j[fresh]]
        self.used["MAG"] = len(t["time_us"])
        return out

    def gnss(self, t: dict | None, gpa: dict | None) -> dict | None:
        if t is None:
            self.notes.append("no GPS records: no GNSS fixes")
            return None
        t = self.select("GPS", t, self.cfg.gps_instance)
        if t is None:
            return None
        t = self.keep("GPS", t, np.isfinite(t["Lat"]) & np.isfinite(t["Lng"]) & np.isfinite(t["Alt"]),
                      "not finite")
        n = len(t["time_us"])
        nan = np.full(n, np.nan)
        t["h_acc"], t["v_acc"], t["s_acc"], t["y_acc"] = nan, nan.copy(), nan.copy(), nan.copy()
        t["has_vz"] = np.ones(n, bool)
        if gpa is not None:
            gpa = self.select("GPA", gpa, self.chosen.get("GPS", 0)) if "I" in gpa else gpa
        if gpa is None or not len(gpa["time_us"]):
            self.notes.append("no GPA records for this GPS: fixes carry no accuracies")
        else:
            j = _nearest(gpa["time_us"], t["time_us"])
            hit = np.abs(gpa["time_us"][j] - t["time_us"]) <= self.cfg.gpa_match_us
            for key, col in (("h_acc", "HAcc"), ("v_acc", "VAcc"), ("s_acc", "SAcc"), ("y_acc", "YAcc")):
                if col in gpa:
                    t[key] = np.where(hit, gpa[col][j], np.nan)
            if "VV" in gpa:
                t["has_vz"] = ~hit | (gpa["VV"][j] != 0)
            self.used["GPA"] = int(hit.sum())
            if not hit.all():
                self.dropped["GPS without a matching GPA"] = int((~hit).sum())
        t = self.one_per_time("GPS", t)
        self.used["GPS"] = len(t["time_us"])
        return t

    def truth(self, t: dict | None, sim2: dict | None) -> dict | None:
        if t is None:
            return None
        t = self.one_per_time("SIM", t)
        lat, lon, alt = np.radians(t["Lat"]), np.radians(t["Lng"]), t["Alt"]
        if all(c in t for c in ("Q1", "Q2", "Q3", "Q4")):
            q = np.stack([t[c] for c in ("Q1", "Q2", "Q3", "Q4")], axis=1)
            q /= np.linalg.norm(q, axis=1, keepdims=True)
        else:
            q = _quat_from_euler_deg(t["Roll"], t["Pitch"], t["Yaw"])
        t["quat"] = q
        if sim2 is not None and all(c in sim2 for c in ("VN", "VE", "VD")) and len(sim2["time_us"]) > 1:
            t["vel"] = np.stack([np.interp(t["time_us"], sim2["time_us"], sim2[c])
                                 for c in ("VN", "VE", "VD")], axis=1)
            self.used["SIM2"] = len(sim2["time_us"])
        elif len(lat) > 2:
            # SIM has no velocity: central differences of its positions (1e-7 deg, ~1 cm, steps)
            ned = lla_to_ned_array(lat, lon, alt, (lat[0], lon[0], alt[0]))
            t["vel"] = np.gradient(ned, t["time_us"] * 1e-6, axis=0)
            self.notes.append("SIM has no velocity and there is no SIM2: truth velocity differenced from positions")
        else:
            t["vel"] = np.full((len(lat), 3), np.nan)
            self.notes.append("SIM has no velocity and too few records to difference: truth velocity unknown")
        t["lat"], t["lon"] = lat, lon
        self.used["SIM"] = len(lat)
        return t

    def origin(self, orgn: dict | None) -> tuple | None:
        ekf = _ekf_origins(orgn)
        if ekf is None:
            return None
        return (math.radians(ekf["Lat"][-1]), math.radians(ekf["Lng"][-1]), float(ekf["Alt"][-1]))

    def ekf(self, name: str, t: dict | None, orgn: dict | None) -> list[ReferenceSample]:
        if t is None:
            return []
        t = self.select(name, t, self.cfg.ekf_core)
        if t is None:
            return []
        ekf = _ekf_origins(orgn)
        if ekf is None:
            self.notes.append(f"no EKF origin (ORGN type 0): {name} positions have no reference point: not used")
            self.dropped[f"{name} without an origin"] = len(t["time_us"])
            return []
        k = np.searchsorted(ekf["time_us"], t["time_us"], side="right") - 1
        k = np.maximum(k, 0)  # an origin logged after the first record holds for it too: the EKF sets it once
        o = {c: ekf[c][k] for c in ("Lat", "Lng", "Alt")}
        if len(np.unique(ekf["Lat"])) > 1 or len(np.unique(ekf["Lng"])) > 1:
            self.notes.append(f"the EKF origin moves during the log: each {name} uses the origin before it")
        # ArduPilot's own flat-Earth offset, so that the EKF's NE maps back onto the lat/lon it fused
        lat, lon = location_offset(o["Lat"], o["Lng"], t["PN"], t["PE"])
        alt = o["Alt"] - t["PD"]
        quat = _quat_from_euler_deg(t["Roll"], t["Pitch"], t["Yaw"]).tolist()
        vel = np.stack([t["VN"], t["VE"], t["VD"]], axis=1).tolist()
        out = [ReferenceSample(ts, name, la, lo, al, tuple(v), tuple(q))
               for ts, la, lo, al, v, q in zip(t["time_us"].tolist(), lat.tolist(), lon.tolist(), alt.tolist(),
                                              vel, quat)]
        self.used[name] = len(out)
        self.used["ORGN"] = len(orgn["time_us"])
        return out

    def ekf_nis(self, name: str, t: dict | None, params: dict[str, float]) -> dict | None:
        """The autopilot EKF's GPS NIS per degree of freedom, by what it tests (``pos_ne``,
        ``pos_d``, ``vel``), and their dof-weighted mean (``all``); None without the records.

        Its test ratio is the squared innovations' sum over the sum of their variances and the
        gate (in hundredths of a sigma, ``EK3_POS_I_GATE``...) squared: times that square it is
        the NIS per dof. The log holds the ratio's square root cut to 0.01 (``int16(100 *
        sqrt)``), so each record stands for a root anywhere in its 0.01 step, taken at that
        step's mean square. Records before the first nonzero one (no GPS tested yet) are left
        out, and a ratio whose gate the log does not give is not guessed."""
        if t is None:
            return None
        t = self.select(name, t, self.cfg.ekf_core)
        if t is None:
            return None
        prefix = "EK3_" if name == "XKF4" else "EK2_"
        out, dof = {}, {}
        for field, (what, gate_name, n) in _RATIO_FIELDS.items():
            gate = params.get(prefix + gate_name)
            if field not in t or not gate:
                continue
            root = t[field][np.isfinite(t[field])]
            tested = np.nonzero(root > 0)[0]
            if len(tested):
                root = root[tested[0]:]
                ratio = root ** 2 + _RATIO_STEP * root + _RATIO_STEP ** 2 / 3  # E[x^2], x uniform in [root, root + step)
                out[what], dof[what] = float(np.mean(ratio)) * max(0.01 * gate, 1.0) ** 2, n
        if not out:
            return None
        out["all"] = sum(out[k] * dof[k] for k in dof) / sum(dof.values())
        self.used[name] = len(t["time_us"])
        return out

    def pos(self, t: dict | None) -> list[ReferenceSample]:
        if t is None:
            return []
        out = [ReferenceSample(int(ts), "POS", math.radians(la), math.radians(lo), float(al), None)
               for ts, la, lo, al in zip(t["time_us"], t["Lat"], t["Lng"], t["Alt"])]
        self.used["POS"] = len(out)
        return out

    def gps_epoch(self, t: dict | None) -> int | None:
        """GPS time at boot, from the week and ms of week of the fixes that have them."""
        if t is None or "GWk" not in t or "GMS" not in t:
            return None
        ok = (t["GWk"] > 0) & (t["Status"] >= 3) if "Status" in t else t["GWk"] > 0
        if not ok.any():
            return None
        gps_us = t["GWk"][ok].astype(np.int64) * _GPS_WEEK_US + t["GMS"][ok].astype(np.int64) * 1000
        offset = gps_us - t["time_us"][ok]
        epoch = int(np.median(offset))
        spread = np.abs(offset - epoch).max()
        if spread > 100_000:
            self.notes.append(f"GPS time and TimeUS disagree by up to {spread / 1e3:.0f} ms (time jumps?)")
        return epoch


def _ekf_origins(orgn: dict | None) -> dict | None:
    """The ORGN records of the EKF origin (``Type`` 0; all of them in logs without ``Type``)."""
    if orgn is None:
        return None
    ekf = orgn["Type"] == 0 if "Type" in orgn else np.ones(len(orgn["time_us"]), bool)
    return {k: v[ekf] for k, v in orgn.items()} if ekf.any() else None


def _quat_from_euler_deg(roll, pitch, yaw) -> np.ndarray:
    """``(n, 4)`` quaternions of ZYX Euler angles in degrees: :func:`navsvc.rotation.euler_to_quat`
    on whole columns (scalar part non-negative, as there)."""
    r, p, y = (np.radians(np.asarray(a, dtype=float)) / 2 for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    q = np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, :1] < 0.0, -q, q)


def location_offset(lat_deg, lon_deg, north_m, east_m) -> tuple[np.ndarray, np.ndarray]:
    """Latitude and longitude (rad) ``north_m``, ``east_m`` from a point, as ArduPilot computes them.

    ArduPilot's ``Location::offset`` works on a sphere of radius 6378100 m with
    the longitude scaled at the mid latitude; its EKF's local NE positions are
    defined by it, so they must be mapped back the same way (WGS-84 would be
    0.3 % off: a metre at 400 m).
    """
    dlat_e7 = np.asarray(north_m, dtype=float) / _LOCATION_SCALING_FACTOR
    lat_e7 = np.asarray(lat_deg, dtype=float) * 1e7 + dlat_e7
    lon_scale = np.maximum(np.cos(np.radians((lat_e7 - dlat_e7 / 2) * 1e-7)), 0.01)
    dlon_e7 = np.asarray(east_m, dtype=float) / _LOCATION_SCALING_FACTOR / lon_scale
    lon_e7 = np.asarray(lon_deg, dtype=float) * 1e7 + dlon_e7
    return np.radians(lat_e7 * 1e-7), np.radians(lon_e7 * 1e-7)


def _nearest(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index into sorted ``times`` of the one nearest to each of ``t``."""
    hi = np.clip(np.searchsorted(times, t), 0, len(times) - 1)
    lo = np.maximum(hi - 1, 0)
    return np.where(np.abs(times[lo] - t) <= np.abs(times[hi] - t), lo, hi)


def _merged(tables: list[dict]) -> dict:
    """Instances' IMU tables as one, in time order (the first's sample first at equal times)."""
    keys = [k for k in tables[0] if all(k in t for t in tables)]
    out = {k: np.concatenate([t[k] for t in tables]) for k in keys}
    order = np.argsort(out["time_us"], kind="stable")
    return {k: v[order] for k, v in out.items()}


def _imu_sample(c: dict, i: int) -> ImuSample:
    m = c["mag"][i]
    return ImuSample(int(c["time_us"][i]), (float(c["GyrX"][i]), float(c["GyrY"][i]), float(c["GyrZ"][i])),
                     (float(c["AccX"][i]), float(c["AccY"][i]), float(c["AccZ"][i])),
                     mag_b=(float(m[0]), float(m[1]), float(m[2])) if math.isfinite(m[0]) else None,
                     sensor_id=int(c["I"][i]) if "I" in c else 0)


def _opt(v: float) -> float | None:
    return float(v) if math.isfinite(v) and v > 0 else None


def _gnss_fix(c: dict, i: int) -> GnssFix:
    spd, crs = float(c["Spd"][i]), math.radians(float(c["GCrs"][i]))
    y_acc = float(c["y_acc"][i])
    return GnssFix(
        time_us=int(c["time_us"][i]), fix_type=int(c["Status"][i]),
        lat_rad=math.radians(float(c["Lat"][i])), lon_rad=math.radians(float(c["Lng"][i])),
        alt_m=float(c["Alt"][i]), vel_ne=(spd * math.cos(crs), spd * math.sin(crs)),
        vel_d=float(c["VZ"][i]) if c["has_vz"][i] else None,
        h_acc_m=_opt(c["h_acc"][i]), v_acc_m=_opt(c["v_acc"][i]), vel_acc_m_s=_opt(c["s_acc"][i]),
        satellites=int(c["NSats"][i]) if "NSats" in c else None,
        yaw_rad=math.radians(float(c["Yaw"][i])) if "Yaw" in c and math.isfinite(y_acc) and y_acc > 0 else None,
        sensor_id=int(c["I"][i]) if "I" in c else 0)


def _truth_sample(c: dict, i: int) -> TruthSample:
    return TruthSample(int(c["time_us"][i]), float(c["lat"][i]), float(c["lon"][i]), float(c["Alt"][i]),
                       tuple(float(x) for x in c["vel"][i]), tuple(float(x) for x in c["quat"][i]))
