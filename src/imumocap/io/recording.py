"""The native recording format: every sample of every channel plus events, append-only.

A recording file (extension ``.imurec``) is

1. the magic line ``imumocap-recording\\n`` (19 bytes);
2. one JSON header line (UTF-8, no raw newline inside, ``\\n``-terminated): format version,
   creation time, app version, the monotonic start time every timestamp is relative to, the
   channel to bone map, sample-rate hints and free metadata;
3. self-delimiting chunks, each ``type (1 byte) | length (uint32 LE) | crc32 (uint32 LE) |
   payload (length bytes)``; the CRC-32 covers the type byte, the length field and the payload.
   ``S`` chunks hold packed little-endian fixed-size sample records (:data:`SAMPLE_DTYPE`,
   80 bytes each), ``E`` chunks a JSON list of events, and the single ``Z`` chunk written by a
   clean close a JSON summary.

The writer (:class:`Recorder`) appends one chunk at least every ``flush_interval_s`` (0.25 s)
and hands it to the operating system at once, so a killed process loses at most the last
interval; it calls ``os.fsync`` every ``fsync_interval_s`` and at close, which bounds what a
power cut loses. The reader (:func:`read_recording`) keeps every whole chunk: after a
truncated or corrupt one it scans forward for the next place where a chunk with a matching CRC
starts and reads on from there, so damage costs only the damaged chunk; one
:class:`RecordingWarning` says how many bytes it skipped, and where. The byte-level description, the version policy and the CSV stream format are in
``docs/recording-format.md``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import mmap
import os
import queue
import re
import struct
import threading
import time
import warnings
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from imumocap import __version__
from imumocap.errors import RecordingError
from imumocap.sensors.sample import Sample

#: First line of every recording.
MAGIC = b"imumocap-recording\n"
#: Major format version written by this code; a reader refuses any other major version.
FORMAT_VERSION = 1
#: Minor version: additions old readers can ignore (new header keys, new chunk types).
FORMAT_MINOR = 0
#: Customary file extension.
EXTENSION = ".imurec"

#: Chunk types.
CHUNK_SAMPLES = b"S"
CHUNK_EVENTS = b"E"
CHUNK_END = b"Z"

#: Chunk head: type, payload length, CRC-32 of (type + length + payload).
_CHUNK_HEAD = struct.Struct("<cII")
CHUNK_HEAD_SIZE = _CHUNK_HEAD.size  # 9
#: A chunk longer than this is taken as corruption (a damaged length field), not read.
MAX_CHUNK_PAYLOAD = 64 * 1024 * 1024
#: The header line may not be longer than this.
MAX_HEADER_BYTES = 16 * 1024 * 1024

#: One sample record, little-endian, fields laid out on their natural alignment (80 bytes).
#: ``t_ns`` is relative to the header's ``start_monotonic_ns``; ``device_t_us`` is -1 and
#: ``accel``/``gyro`` are NaN where the device sends none; ``flags`` is reserved (0).
SAMPLE_DTYPE = np.dtype(
    [
        ("t_ns", "<i8"),
        ("q", "<f8", (4,)),
        ("device_t_us", "<i8"),
        ("accel", "<f4", (3,)),
        ("gyro", "<f4", (3,)),
        ("seq", "<u4"),
        ("channel", "<u2"),
        ("flags", "<u2"),
    ]
)
_SAMPLE_STRUCT = struct.Struct("<q4dq3f3fIHH")
SAMPLE_RECORD_SIZE = _SAMPLE_STRUCT.size
assert SAMPLE_RECORD_SIZE == SAMPLE_DTYPE.itemsize == 80

#: At most this many records go into one sample chunk (bounds what one bad chunk costs).
MAX_RECORDS_PER_CHUNK = 16384

#: Event kinds the app writes. Any other kind is kept and read back as is.
EVENT_PHASE = "phase"  # calibration wizard entered a phase; data: name
EVENT_SAMPLE = "sample"  # calibration wizard sampled a pose; data: pose
EVENT_RECALIBRATE = "recalibrate"
EVENT_DISCONNECT = "disconnect"  # data: channel (and/or port), reason
EVENT_RECONNECT = "reconnect"
EVENT_NOTE = "note"  # data: text

#: Pose names of the calibration wizard, in schedule order.
POSES = ("attention", "tpose", "bow", "attention_final")

_NAN3 = (math.nan, math.nan, math.nan)


class RecordingWarning(UserWarning):
    """A recording was read only in part (damaged or truncated data was skipped).

    The message stands alone as one line (it names the file and what was skipped); the command
    line prints it as ``imumocap: warning: <message>``.
    """


# ------------------------------------------------------------------------------------------
# In-memory recording
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Recording:
    """A whole recording in memory, one row per sample, in file (arrival) order.

    Arrays are read-only. Rows from different reader threads may be slightly out of time order;
    use ``np.argsort(rec.t_s, kind="stable")`` where order matters.

    Attributes
    ----------
    t_s : ndarray (N,) float64
        Receive time in seconds from the recording's start time.
    channel : ndarray (N,) int64
        Sensor channel.
    q_ref_sensor : ndarray (N, 4) float64
        Orientation as the sensor reported it, (w, x, y, z), in the sensor's reference frame,
        before any calibration.
    seq : ndarray (N,) int64
        Per-channel sequence number assigned by the reader.
    device_t_us : ndarray (N,) int64
        The device's own timestamp in microseconds, -1 where absent.
    accel, gyro : ndarray (N, 3) float64
        Accelerometer (m/s^2) and gyroscope (rad/s) in the sensor frame, NaN where absent.
    events : tuple of (t_s, kind, dict)
        Events in file order, ``t_s`` on the same time base as the samples.
    header : dict
        The file header (see ``docs/recording-format.md``).
    skipped_bytes : int
        Bytes that could not be read (damaged or truncated chunks), the total of
        ``skipped_ranges``.
    complete : bool
        Whether the file holds the end chunk of a clean close and nothing was skipped.
    skipped_ranges : tuple of (start, end)
        The byte ranges ``[start, end)`` of the file that were skipped, in file order.
    """

    t_s: np.ndarray
    channel: np.ndarray
    q_ref_sensor: np.ndarray
    seq: np.ndarray
    device_t_us: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    events: tuple[tuple[float, str, dict[str, Any]], ...] = ()
    header: dict[str, Any] = field(default_factory=dict)
    skipped_bytes: int = 0
    complete: bool = True
    skipped_ranges: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        n = int(np.shape(self.t_s)[0]) if np.ndim(self.t_s) == 1 else -1
        shapes = {
            "t_s": (n,),
            "channel": (n,),
            "q_ref_sensor": (n, 4),
            "seq": (n,),
            "device_t_us": (n,),
            "accel": (n, 3),
            "gyro": (n, 3),
        }
        dtypes = {
            "t_s": np.float64,
            "channel": np.int64,
            "q_ref_sensor": np.float64,
            "seq": np.int64,
            "device_t_us": np.int64,
            "accel": np.float64,
            "gyro": np.float64,
        }
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name), dtype=dtypes[name])
            if n < 0 or arr.shape != shape:
                raise ValueError(f"Recording.{name}: shape {arr.shape}, expected {shape}")
            if arr.flags.writeable:
                # The caller's own array is copied; one made here (asarray converted) is not.
                arr = arr.copy() if arr is getattr(self, name) else arr
                arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "events", tuple(self.events))

    @classmethod
    def from_arrays(
        cls,
        t_s: Any,
        channel: Any,
        q_ref_sensor: Any,
        *,
        seq: Any = None,
        device_t_us: Any = None,
        accel: Any = None,
        gyro: Any = None,
        events: Any = (),
        header: Mapping[str, Any] | None = None,
    ) -> Recording:
        """Build a recording from arrays; missing optional columns take their absent values.

        ``seq`` defaults to 0, 1, 2, ... per channel in row order.
        """
        t_s = np.asarray(t_s, dtype=np.float64).reshape(-1)
        n = t_s.shape[0]
        channel = np.asarray(channel, dtype=np.int64)
        if seq is None and channel.shape == (n,):
            seq = _per_channel_counter(channel)
        elif seq is None:
            seq = np.zeros(n, np.int64)
        return cls(
            t_s=t_s,
            channel=channel,
            q_ref_sensor=np.asarray(q_ref_sensor, dtype=np.float64),
            seq=np.asarray(seq, dtype=np.int64),
            device_t_us=(
                np.full(n, -1, np.int64)
                if device_t_us is None
                else np.asarray(device_t_us, np.int64)
            ),
            accel=np.full((n, 3), np.nan) if accel is None else np.asarray(accel, np.float64),
            gyro=np.full((n, 3), np.nan) if gyro is None else np.asarray(gyro, np.float64),
            events=tuple((float(t), str(k), dict(d)) for t, k, d in events),
            header=dict(header or {}),
        )

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample (0 for fewer than two samples)."""
        if len(self) < 2:
            return 0.0
        return float(self.t_s.max() - self.t_s.min())

    def channels(self) -> list[int]:
        """The channels present, ascending."""
        return [int(c) for c in np.unique(self.channel)]

    def channel_to_bone(self) -> dict[int, str]:
        """The channel to bone map stored in the header (empty if none was stored)."""
        raw = self.header.get("channels") or {}
        return {int(k): str(v) for k, v in raw.items()}

    def select(self, mask: np.ndarray) -> Recording:
        """The rows where boolean ``mask`` is true (events and header kept)."""
        return replace(
            self,
            t_s=_frozen(self.t_s[mask]),
            channel=_frozen(self.channel[mask]),
            q_ref_sensor=_frozen(self.q_ref_sensor[mask]),
            seq=_frozen(self.seq[mask]),
            device_t_us=_frozen(self.device_t_us[mask]),
            accel=_frozen(self.accel[mask]),
            gyro=_frozen(self.gyro[mask]),
        )

    def samples_for(self, channel: int) -> Recording:
        """The rows of one channel, in file order (events and header kept)."""
        return self.select(self.channel == int(channel))

    def sorted_by_time(self) -> Recording:
        """The rows in time order (stable: equal times keep file order)."""
        order = np.argsort(self.t_s, kind="stable")
        return self.select(order)

    def has_accel(self) -> bool:
        return bool(np.isfinite(self.accel).any())

    def has_gyro(self) -> bool:
        return bool(np.isfinite(self.gyro).any())

    def events_of(self, kind: str) -> list[tuple[float, str, dict[str, Any]]]:
        return [e for e in self.events if e[1] == kind]

    def calibration_runs(self) -> list[dict[str, float]]:
        """Pose sample times of each calibration run, in order.

        A run starts at each ``sample`` event of the ``attention`` pose; each later pose sample
        belongs to the current run. Returns a list of dicts pose name -> ``t_s``.
        """
        runs: list[dict[str, float]] = []
        for t, kind, data in self.events:
            if kind != EVENT_SAMPLE:
                continue
            pose = str(data.get("pose", data.get("name", "")))
            if not pose:
                continue
            if pose == POSES[0] or not runs:
                runs.append({})
            runs[-1][pose] = float(t)
        return runs

    def calibration_times(self, run: int = 0) -> dict[str, float]:
        """Pose name -> ``t_s`` at which the wizard sampled it, for one calibration run.

        Parameters
        ----------
        run : int
            Which run (see :meth:`calibration_runs`): 0, the first, calibrates the recording
            from the start; -1 is the last recalibration.

        Returns
        -------
        dict
            Possibly empty (a recording made without the wizard carries no calibration events).
        """
        runs = self.calibration_runs()
        if not runs:
            return {}
        try:
            return dict(runs[run])
        except IndexError:
            raise RecordingError(
                f"recording has {len(runs)} calibration run(s), no run {run}"
            ) from None

    def iter_samples(self, t0_ns: int = 0) -> Iterator[Sample]:
        """Rows as :class:`Sample` tuples, ``t_ns = t0_ns + round(t_s * 1e9)``, in row order."""
        t_ns = np.rint(self.t_s * 1e9).astype(np.int64) + int(t0_ns)
        for i in range(len(self)):
            yield self.sample_at(i, int(t_ns[i]))

    def sample_at(self, i: int, t_ns: int) -> Sample:
        """Row ``i`` as a :class:`Sample` received at ``t_ns``."""
        a = self.accel[i]
        g = self.gyro[i]
        dev = int(self.device_t_us[i])
        q = self.q_ref_sensor[i]
        return Sample(
            channel=int(self.channel[i]),
            t_ns=int(t_ns),
            q_ref_sensor=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
            seq=int(self.seq[i]),
            device_t_us=None if dev < 0 else dev,
            accel=(float(a[0]), float(a[1]), float(a[2])) if np.isfinite(a).all() else None,
            gyro=(float(g[0]), float(g[1]), float(g[2])) if np.isfinite(g).all() else None,
        )


def _frozen(arr: np.ndarray) -> np.ndarray:
    """Mark a freshly made array read-only, so :class:`Recording` takes it without a copy."""
    arr.flags.writeable = False
    return arr


def _per_channel_counter(channel: np.ndarray) -> np.ndarray:
    """0, 1, 2, ... within each channel, in row order."""
    seq = np.zeros(channel.shape[0], dtype=np.int64)
    for ch in np.unique(channel):
        idx = np.flatnonzero(channel == ch)
        seq[idx] = np.arange(idx.shape[0])
    return seq


# ------------------------------------------------------------------------------------------
# Chunks
# ------------------------------------------------------------------------------------------


def encode_chunk(kind: bytes, payload: bytes) -> bytes:
    """One chunk: head (type, length, CRC-32 over type + length + payload) and payload."""
    if len(kind) != 1:
        raise ValueError(f"chunk type must be one byte, got {kind!r}")
    if len(payload) > MAX_CHUNK_PAYLOAD:
        raise ValueError(f"chunk payload of {len(payload)} bytes exceeds {MAX_CHUNK_PAYLOAD}")
    length = struct.pack("<I", len(payload))
    crc = zlib.crc32(payload, zlib.crc32(kind + length))
    return _CHUNK_HEAD.pack(kind, len(payload), crc) + payload


def _pack_sample(s: Sample, t0_ns: int) -> bytes:
    q = s.q_ref_sensor
    a = s.accel if s.accel is not None else _NAN3
    g = s.gyro if s.gyro is not None else _NAN3
    dev = -1 if s.device_t_us is None else s.device_t_us
    return _SAMPLE_STRUCT.pack(
        s.t_ns - t0_ns,
        q[0],
        q[1],
        q[2],
        q[3],
        dev,
        a[0],
        a[1],
        a[2],
        g[0],
        g[1],
        g[2],
        s.seq & 0xFFFFFFFF,
        s.channel,
        0,
    )


def _event_record(kind: str, t_ns_rel: int, data: Mapping[str, Any]) -> dict[str, Any]:
    return {"t_ns": int(t_ns_rel), "kind": str(kind), "data": dict(data)}


def _events_chunk(records: list[dict[str, Any]]) -> bytes:
    return encode_chunk(CHUNK_EVENTS, json.dumps(records, allow_nan=False).encode("ascii"))


def _make_header(
    *,
    start_ns: int,
    channel_to_bone: Mapping[int, str] | None,
    sample_rate_hz: Mapping[int, float] | float | None,
    meta: Mapping[str, Any] | None,
) -> dict[str, Any]:
    now = time.time_ns()
    if isinstance(sample_rate_hz, Mapping):
        rates: Any = {str(int(k)): float(v) for k, v in sample_rate_hz.items()}
    elif sample_rate_hz is None:
        rates = None
    else:
        rates = float(sample_rate_hz)
    return {
        "format": "imumocap-recording",
        "format_version": FORMAT_VERSION,
        "format_minor": FORMAT_MINOR,
        "created_utc": _dt.datetime.fromtimestamp(now / 1e9, tz=_dt.timezone.utc).isoformat(),
        "created_unix_ns": now,
        "app": "imumocap",
        "app_version": __version__,
        "start_monotonic_ns": int(start_ns),
        "sample_record": "t_ns<i8 q<f8[4] device_t_us<i8 accel<f4[3] gyro<f4[3] seq<u4 "
        "channel<u2 flags<u2",
        "channels": {str(int(k)): str(v) for k, v in (channel_to_bone or {}).items()},
        "sample_rate_hz": rates,
        "meta": dict(meta or {}),
    }


def _encode_header(header: Mapping[str, Any]) -> bytes:
    try:
        text = json.dumps(header, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as e:
        raise RecordingError(f"recording header is not plain JSON data: {e}") from e
    return MAGIC + text.encode("ascii") + b"\n"


def _open_new(path: Path, overwrite: bool) -> Any:
    try:
        return open(path, "wb" if overwrite else "xb", buffering=0)
    except FileExistsError:
        raise RecordingError(f"{path}: already exists (refusing to overwrite it)") from None
    except FileNotFoundError:
        raise RecordingError(f"{path}: folder {path.parent} does not exist") from None
    except IsADirectoryError:
        raise RecordingError(f"{path}: is a folder") from None
    except OSError as e:
        raise RecordingError(f"{path}: cannot create: {e.strerror}") from None


def _write_all(fh: Any, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = fh.write(view)
        if n is None:  # pragma: no cover - only for non-blocking files
            continue
        view = view[n:]


# ------------------------------------------------------------------------------------------
# Writer
# ------------------------------------------------------------------------------------------


class Recorder:
    """Append samples and events to a new recording file from any thread.

    ``add_sample`` only puts the sample on a :class:`queue.SimpleQueue`, so it never blocks the
    reader thread that calls it (it fits ``LatestSampleBuffer.add_listener``). A writer thread
    packs what arrived into chunks and writes them, with a flush to the operating system, at
    least every ``flush_interval_s``; it fsyncs every ``fsync_interval_s`` and at close.

    Parameters
    ----------
    path : str or PathLike
        File to create. An existing file is an error unless ``overwrite`` is true.
    header_meta : mapping, optional
        Free JSON-ready metadata stored in the header under ``meta`` (for example the
        configuration's ``body`` section).
    channel_to_bone : mapping int -> str, optional
        Stored in the header under ``channels``.
    sample_rate_hz : float or mapping channel -> float, optional
        Expected rate(s), a hint for readers.
    start_ns : int, optional
        Monotonic time (``time.monotonic_ns()`` clock, the clock of ``Sample.t_ns``) that file
        timestamps are relative to; default now.
    overwrite : bool
        Replace an existing file.
    flush_interval_s, fsync_interval_s : float
        Write/flush cadence and fsync cadence of the writer thread.

    Raises
    ------
    RecordingError
        The file exists (and ``overwrite`` is false) or cannot be created.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        header_meta: Mapping[str, Any] | None = None,
        *,
        channel_to_bone: Mapping[int, str] | None = None,
        sample_rate_hz: Mapping[int, float] | float | None = None,
        start_ns: int | None = None,
        overwrite: bool = False,
        flush_interval_s: float = 0.25,
        fsync_interval_s: float = 2.0,
    ) -> None:
        if not (0.0 < flush_interval_s <= 60.0):
            raise ValueError(f"flush_interval_s must be in (0, 60] s, got {flush_interval_s}")
        if not (0.0 < fsync_interval_s <= 3600.0):
            raise ValueError(f"fsync_interval_s must be in (0, 3600] s, got {fsync_interval_s}")
        self.path = Path(path)
        self.start_ns = time.monotonic_ns() if start_ns is None else int(start_ns)
        self.header = _make_header(
            start_ns=self.start_ns,
            channel_to_bone=channel_to_bone,
            sample_rate_hz=sample_rate_hz,
            meta=header_meta,
        )
        head = self._encode_head()
        self._flush_interval_s = float(flush_interval_s)
        self._fsync_interval_s = float(fsync_interval_s)
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._fh = _open_new(self.path, overwrite)
        try:
            _write_all(self._fh, head)
            os.fsync(self._fh.fileno())
        except OSError as e:
            self._fh.close()
            raise RecordingError(f"{self.path}: cannot write: {e.strerror}") from None
        self._closed = False
        self._stop = threading.Event()
        self._dropped = 0
        self._bad = 0
        self._error: BaseException | None = None
        self.samples_written = 0
        self.events_written = 0
        self.bytes_written = len(head)
        self.chunks_written = 0
        self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        self._thread.start()

    # -- producer side (any thread) ---------------------------------------------------------

    def add_sample(self, sample: Sample) -> None:
        """Queue one sample; never blocks. After :meth:`close` samples are counted and dropped."""
        if self._closed:
            self._dropped += 1  # rare and only a diagnostic: no lock needed
            return
        self._queue.put(sample)

    __call__ = add_sample

    def add_event(self, kind: str, t_ns: int | None = None, **data: Any) -> None:
        """Queue an event at monotonic time ``t_ns`` (default now) with JSON-ready ``data``.

        Kinds the app writes: ``phase`` (name=...), ``sample`` (pose=...), ``recalibrate``,
        ``disconnect`` / ``reconnect`` (channel=..., reason=...), ``note`` (text=...).

        Raises
        ------
        RecordingError
            ``data`` is not plain JSON data, or the recorder is closed.
        """
        if self._closed:
            raise RecordingError(f"{self.path}: recorder is closed")
        t = time.monotonic_ns() if t_ns is None else int(t_ns)
        record = _event_record(kind, t - self.start_ns, data)
        try:
            json.dumps(record, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise RecordingError(f"event {kind!r}: data is not plain JSON data: {e}") from e
        self._queue.put(record)

    def add_wizard_event(self, event: tuple[str, str, float]) -> None:
        """Queue a calibration wizard event ``(kind, name, t_s)``, ``t_s`` on the monotonic
        clock in seconds: ``("phase", name, t)`` or ``("sample", pose, t)``."""
        kind, name, t_s = event
        t_ns = round(float(t_s) * 1e9)
        if kind == EVENT_SAMPLE:
            self.add_event(kind, t_ns, pose=str(name))
        else:
            self.add_event(kind, t_ns, name=str(name))

    def add_note(self, text: str, t_ns: int | None = None) -> None:
        self.add_event(EVENT_NOTE, t_ns, text=str(text))

    def status(self) -> dict[str, Any]:
        """Counters: samples/events written, bytes, chunks, dropped after close, writer error."""
        return {
            "path": str(self.path),
            "samples_written": self.samples_written,
            "events_written": self.events_written,
            "bytes_written": self.bytes_written,
            "chunks_written": self.chunks_written,
            "bad_samples": self._bad,
            "dropped_after_close": self._dropped,
            "error": None if self._error is None else str(self._error),
            "closed": self._closed,
        }

    # -- writer thread ----------------------------------------------------------------------

    def _run(self) -> None:
        samples: list[bytes] = []
        events: list[dict[str, Any]] = []
        next_fsync = time.monotonic() + self._fsync_interval_s
        next_flush = time.monotonic() + self._flush_interval_s
        while True:
            # One wakeup per interval whatever the sample rate: producers only ever append to
            # the queue, and this thread takes everything that is there at each tick.
            stopping = self._stop.wait(max(0.0, next_flush - time.monotonic()))
            now = time.monotonic()
            next_flush = now + self._flush_interval_s
            for _ in range(self._queue.qsize()):
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if isinstance(item, dict):
                    events.append(item)
                    continue
                try:
                    samples.append(self._pack(item))
                except (TypeError, ValueError, IndexError, struct.error, OverflowError):
                    self._bad += 1
            if self._error is None and (samples or events or stopping):
                try:
                    self._write_pending(samples, events)
                    if stopping or now >= next_fsync:
                        os.fsync(self._fh.fileno())
                        next_fsync = now + self._fsync_interval_s
                except OSError as e:
                    # Keep draining so producers never block; close() reports the error.
                    self._error = e
            samples.clear()
            events.clear()
            if stopping and self._queue.empty():
                break
        try:
            if self._error is None:
                self._write_end()
                os.fsync(self._fh.fileno())
        except OSError as e:
            self._error = e
        finally:
            self._fh.close()

    # -- format hooks (a subclass writes another format with the same threading) --------------

    def _encode_head(self) -> bytes:
        return _encode_header(self.header)

    def _pack(self, sample: Sample) -> bytes:
        return _pack_sample(sample, self.start_ns)

    def _write_end(self) -> None:
        summary = {
            "samples": self.samples_written,
            "events": self.events_written,
            "bad_samples": self._bad,
            "end_t_ns": time.monotonic_ns() - self.start_ns,
        }
        self._write_chunk(CHUNK_END, json.dumps(summary).encode("ascii"))

    def _write_chunk(self, kind: bytes, payload: bytes) -> None:
        data = encode_chunk(kind, payload)
        _write_all(self._fh, data)
        self.bytes_written += len(data)
        self.chunks_written += 1

    def _write_pending(self, samples: list[bytes], events: list[dict[str, Any]]) -> None:
        # Events go first: an event is usually about the samples around it, and a chunk of
        # events is small, so a kill mid-write is most likely to cost samples, not events.
        if events:
            data = _events_chunk(events)
            _write_all(self._fh, data)
            self.bytes_written += len(data)
            self.chunks_written += 1
            self.events_written += len(events)
        for i in range(0, len(samples), MAX_RECORDS_PER_CHUNK):
            part = samples[i : i + MAX_RECORDS_PER_CHUNK]
            self._write_chunk(CHUNK_SAMPLES, b"".join(part))
            self.samples_written += len(part)

    # -- closing ------------------------------------------------------------------------------

    def close(self) -> None:
        """Write what is queued, the end chunk, fsync and close. Idempotent.

        Samples queued before ``close`` is called are written; a sample that a reader thread
        hands over while ``close`` runs may be dropped (stop or detach the source first).

        Raises
        ------
        RecordingError
            Writing failed at some point (for example the disk is full); the file holds what
            was written before the failure.
        """
        self._closed = True
        self._stop.set()
        self._thread.join()
        if self._error is not None:
            err = self._error
            strerror = getattr(err, "strerror", None) or str(err)
            raise RecordingError(f"{self.path}: writing the recording failed: {strerror}")

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_recording(
    recording: Recording, path: str | os.PathLike[str], *, overwrite: bool = False
) -> None:
    """Write an in-memory recording to a new file (for example a converted CSV stream).

    The header's ``meta``, ``channels`` and ``sample_rate_hz`` are kept; timestamps are written
    relative to a start time of 0 with nanosecond resolution.
    """
    p = Path(path)
    old = recording.header
    header = _make_header(
        start_ns=0,
        channel_to_bone={int(k): v for k, v in (old.get("channels") or {}).items()},
        sample_rate_hz=None,
        meta=old.get("meta"),
    )
    header["sample_rate_hz"] = old.get("sample_rate_hz")
    head = _encode_header(header)
    n = len(recording)
    rec = np.zeros(n, dtype=SAMPLE_DTYPE)
    rec["t_ns"] = np.rint(recording.t_s * 1e9).astype(np.int64)
    rec["q"] = recording.q_ref_sensor
    rec["device_t_us"] = recording.device_t_us
    rec["accel"] = recording.accel
    rec["gyro"] = recording.gyro
    rec["seq"] = recording.seq & 0xFFFFFFFF
    rec["channel"] = recording.channel
    fh = _open_new(p, overwrite)
    try:
        _write_all(fh, head)
        # Events go just before the sample chunk they fall in, as in a live recording.
        events = sorted(recording.events, key=lambda e: e[0])
        records = [_event_record(k, round(t * 1e9), d) for t, k, d in events]
        next_event = 0
        for i in range(0, n, MAX_RECORDS_PER_CHUNK):
            part = rec[i : i + MAX_RECORDS_PER_CHUNK]
            t_last = int(part["t_ns"].max())
            stop = next_event
            while stop < len(records) and records[stop]["t_ns"] <= t_last:
                stop += 1
            if stop > next_event:
                _write_all(fh, _events_chunk(records[next_event:stop]))
                next_event = stop
            _write_all(fh, encode_chunk(CHUNK_SAMPLES, part.tobytes()))
        if next_event < len(records):
            _write_all(fh, _events_chunk(records[next_event:]))
        summary = {"samples": n, "events": len(events), "bad_samples": 0}
        _write_all(fh, encode_chunk(CHUNK_END, json.dumps(summary).encode("ascii")))
        os.fsync(fh.fileno())
    except OSError as e:
        raise RecordingError(f"{p}: cannot write: {e.strerror}") from None
    finally:
        fh.close()


# ------------------------------------------------------------------------------------------
# Reader
# ------------------------------------------------------------------------------------------


def _read_header(data: Any, path: Path) -> tuple[dict[str, Any], int]:
    if bytes(data[: len(MAGIC)]) != MAGIC:
        start = bytes(data[:32])
        if not start:
            raise RecordingError(f"{path}: empty file (not an imumocap recording)")
        hint = ""
        if start[:4].lower().startswith(b"t_s") or b"," in start:
            hint = "; a CSV stream? read it with read_csv_stream"
        raise RecordingError(f"{path}: not an imumocap recording (bad magic{hint})")
    end = data.find(b"\n", len(MAGIC), len(MAGIC) + MAX_HEADER_BYTES)
    if end < 0:
        raise RecordingError(f"{path}: recording header is truncated")
    line = bytes(data[len(MAGIC) : end])
    try:
        header = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RecordingError(f"{path}: recording header is not valid JSON: {e}") from None
    if not isinstance(header, dict):
        raise RecordingError(f"{path}: recording header is not a JSON object")
    version = header.get("format_version")
    if version != FORMAT_VERSION:
        raise RecordingError(
            f"{path}: recording format version {version!r} is not supported "
            f"(this imumocap {__version__} reads version {FORMAT_VERSION})"
        )
    if not isinstance(header.get("start_monotonic_ns"), int):
        raise RecordingError(f"{path}: recording header has no start_monotonic_ns")
    return header, end + 1


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a whole recording file.

    Every whole chunk is kept. A damaged chunk (bad CRC, impossible length, sample payload
    not a whole number of records, events that are not JSON) is skipped: reading goes on at
    the next position where a whole chunk of a known type with a matching CRC starts, so only
    the damaged chunk is lost. A truncated tail is skipped the same way. One
    :class:`RecordingWarning` (a self-contained line) reports what was skipped, and
    ``Recording.skipped_bytes`` / ``skipped_ranges`` say how much and where. Chunks of
    unknown type (from a newer minor version) are skipped silently.

    Raises
    ------
    RecordingError
        Missing or unreadable file, not a recording, or an unsupported format version.
    """
    p = Path(path)
    try:
        fh = open(p, "rb")
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such recording") from None
    except IsADirectoryError:
        raise RecordingError(f"{p}: is a folder, not a recording") from None
    except OSError as e:
        raise RecordingError(f"{p}: cannot read: {e.strerror}") from None
    with fh:
        try:
            size = os.fstat(fh.fileno()).st_size
            # Map rather than read: only the sample payloads are copied (once, by the join).
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) if size else None
        except (OSError, ValueError):
            mm = None
        if mm is None:
            try:
                data: Any = fh.read()
            except OSError as e:
                raise RecordingError(f"{p}: cannot read: {e.strerror}") from None
            return _parse(p, data)
        try:
            return _parse(p, mm)
        finally:
            mm.close()


#: Chunk types a resynchronising reader looks for (a chunk of a newer minor version's type
#: right after damage is skipped with it).
_RESYNC_KINDS = re.compile(b"[SEZ]")


def _chunk_at(view: memoryview, pos: int, size: int) -> tuple[bytes, int] | None:
    """(type, payload end) if a chunk whose CRC matches starts at ``pos``, else None."""
    if size - pos < CHUNK_HEAD_SIZE:
        return None
    kind, length, crc = _CHUNK_HEAD.unpack_from(view, pos)
    end = pos + CHUNK_HEAD_SIZE + length
    if length > MAX_CHUNK_PAYLOAD or end > size:
        return None
    if kind == CHUNK_SAMPLES and length % SAMPLE_RECORD_SIZE:
        return None
    # Event and end chunks hold JSON (a list or an object): a cheap test before the CRC of a
    # possibly long payload, which keeps scanning through damage fast.
    if kind != CHUNK_SAMPLES and (length == 0 or view[pos + CHUNK_HEAD_SIZE] not in b"[{"):
        return None
    with view[pos + CHUNK_HEAD_SIZE : end] as payload:
        if zlib.crc32(payload, zlib.crc32(view[pos : pos + 5])) != crc:
            return None
    return kind, end


def _resync(data: Any, view: memoryview, bad: int, size: int) -> int:
    """Where reading goes on after a bad chunk at ``bad``: the next position holding a whole
    chunk of a known type with a matching CRC, else ``size``."""
    for m in _RESYNC_KINDS.finditer(data, bad + 1):
        q = m.start()
        if size - q < CHUNK_HEAD_SIZE:
            break
        if _chunk_at(view, q, size) is not None:
            return q
    return size


def _parse(p: Path, data: Any) -> Recording:
    """Read a recording from a bytes-like object (bytes or a read-only mmap)."""
    header, pos = _read_header(data, p)
    size = len(data)
    sample_parts: list[memoryview] = []
    raw_events: list[Any] = []
    complete = False
    problems: list[tuple[int, int, str]] = []  # (start, end, what) of each skipped range
    with memoryview(data) as view:
        while pos < size:
            problem = ""
            skip_to = -1  # where to read on after a bad but well-delimited chunk
            if size - pos < CHUNK_HEAD_SIZE:
                problem = "truncated chunk head"
                kind, length, crc = b"", 0, 0
            else:
                kind, length, crc = _CHUNK_HEAD.unpack_from(view, pos)
            body_start = pos + CHUNK_HEAD_SIZE
            body_end = body_start + length
            if problem:
                pass
            elif length > MAX_CHUNK_PAYLOAD:
                problem = f"impossible chunk length {length}"
            elif body_end > size:
                problem = "truncated chunk"
            else:
                payload = view[body_start:body_end]
                if zlib.crc32(payload, zlib.crc32(view[pos : pos + 5])) != crc:
                    problem = "chunk checksum mismatch"
                elif kind == CHUNK_SAMPLES and length % SAMPLE_RECORD_SIZE:
                    problem = "sample chunk is not a whole number of records"
                    skip_to = body_end
                elif kind == CHUNK_SAMPLES:
                    sample_parts.append(payload)
                    pos = body_end
                    continue
                elif kind == CHUNK_EVENTS:
                    try:
                        batch = json.loads(bytes(payload).decode("utf-8"))
                        raw_events.extend(batch if isinstance(batch, list) else [batch])
                    except (UnicodeDecodeError, json.JSONDecodeError):
                        problem = "event chunk is not valid JSON"
                        skip_to = body_end
                elif kind == CHUNK_END:
                    complete = True
                # Other chunk types come from a newer minor version: skip them.
                payload.release()
                if not problem:
                    pos = body_end
                    continue
            if skip_to < 0:
                # A damaged chunk: if its length still points at a good chunk (or the end of
                # the file), only this chunk is lost; else scan for the next good chunk.
                if body_end == size or (
                    pos < body_end < size and _chunk_at(view, body_end, size) is not None
                ):
                    skip_to = body_end
                else:
                    skip_to = _resync(data, view, pos, size)
            problems.append((pos, skip_to, problem))
            pos = skip_to
        sample_bytes = b"".join(sample_parts)
        for part in sample_parts:
            part.release()  # the mmap cannot close while views of it exist
    ranges = _merge_ranges(problems)
    skipped = sum(b - a for a, b in ranges)
    if ranges:
        complete = False
        first_at, _end, first = problems[0]
        if len(ranges) == 1 and ranges[0][1] == size:
            what = f"skipped the last {skipped} bytes"
        else:
            what = (
                f"skipped {skipped} damaged bytes in {len(ranges)} place(s) and read on "
                f"after each ({len(sample_bytes) // SAMPLE_RECORD_SIZE} samples kept)"
            )
        warnings.warn(
            f"{p}: {first} at byte {first_at}; {what}",
            RecordingWarning,
            stacklevel=3,
        )
    recs = np.frombuffer(sample_bytes, dtype=SAMPLE_DTYPE)
    events: list[tuple[float, str, dict[str, Any]]] = []
    for ev in raw_events:
        # A well-formed chunk with a malformed event (another writer's bug): skip that event.
        if not isinstance(ev, dict) or not isinstance(ev.get("t_ns"), int) or "kind" not in ev:
            continue
        data_ = ev.get("data")
        events.append((ev["t_ns"] / 1e9, str(ev["kind"]), data_ if isinstance(data_, dict) else {}))
    return Recording(
        t_s=_frozen(recs["t_ns"] / 1e9),
        channel=_frozen(recs["channel"].astype(np.int64)),
        q_ref_sensor=_frozen(recs["q"].astype(np.float64)),
        seq=_frozen(recs["seq"].astype(np.int64)),
        device_t_us=_frozen(recs["device_t_us"].astype(np.int64)),
        accel=_frozen(recs["accel"].astype(np.float64)),
        gyro=_frozen(recs["gyro"].astype(np.float64)),
        events=tuple(events),
        header=header,
        skipped_bytes=skipped,
        complete=complete,
        skipped_ranges=tuple(ranges),
    )


def _merge_ranges(problems: list[tuple[int, int, str]]) -> list[tuple[int, int]]:
    """The skipped ``[start, end)`` ranges with touching ones joined."""
    out: list[tuple[int, int]] = []
    for a, b, _what in problems:
        if out and out[-1][1] == a:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


#: Bytes :func:`open_stream` looks at to tell the formats apart.
_SNIFF_BYTES = 4096


def open_stream(path: str | os.PathLike[str]) -> Recording:
    """Read a native recording or a CSV stream, telling them apart by content and name.

    A file that starts with the recording magic, or whose name ends in ``.imurec``, or that
    starts like the magic (``imumocap``), is read as a recording, so a damaged one reports the
    recording's own error (bad magic, damaged header). Other text whose first line looks like
    a CSV header (it has a comma) is read as a CSV stream, with that reader's line-numbered
    errors. Anything else is neither.

    Raises
    ------
    RecordingError
        Missing file, a folder, a damaged recording, a bad CSV stream, or a file that is
        neither an imumocap recording nor a CSV stream.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(_SNIFF_BYTES)
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{p}: is a folder, not a recording") from None
    except OSError as e:
        raise RecordingError(f"{p}: cannot read: {e.strerror}") from None
    if (
        head.startswith(MAGIC)
        or p.suffix.lower() == EXTENSION
        or head.startswith(MAGIC[:8])  # "imumocap": a recording whose magic line is damaged
    ):
        return read_recording(p)
    neither = f"{p}: neither an imumocap recording nor a CSV stream"
    if not head:
        raise RecordingError(f"{neither} (empty file)")
    if not _looks_like_csv(head):
        raise RecordingError(neither)
    from imumocap.io.csvstream import read_csv_stream  # imports this module

    return read_csv_stream(p)


def _looks_like_csv(head: bytes) -> bool:
    """Whether the first bytes are text whose first row (after comments) has a comma."""
    if b"\0" in head:
        return False
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 3:  # not just a character cut by the sniff window
            return False
        text = head[: e.start].decode("utf-8-sig")
    for line in text.splitlines():
        s = line.strip()
        if s and not s.startswith("#"):
            return "," in s
    # Only comments and blank lines so far: text, let the CSV reader decide.
    return True


def is_recording(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` starts with the recording magic line (False if unreadable)."""
    try:
        with open(path, "rb") as fh:
            return fh.read(len(MAGIC)) == MAGIC
    except OSError:
        return False
