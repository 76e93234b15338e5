"""Headless pipeline: a recorded (or simulated) session to solved poses, files and scores.

The steps, each a function so tests and tools can call them on their own:

1. :func:`load_stream` reads a native recording (``.imurec``) or a CSV stream
   (``t_s,channel,qw,qx,qy,qz``);
2. :func:`calibration_instants` finds when the poses were held: the recording's wizard events,
   else times given by the user, else the default wizard schedule (4 s countdowns back to back
   from the first sample: attention at 4 s, T-pose at 8 s, attention again at 12 s);
3. :func:`resample_channels` brings every channel onto one frame clock (slerp between the two
   samples around each frame time, or latest-sample-hold);
4. :func:`solve_stream` calibrates with the readings at the pose instants (Eq. 2-8; averaged
   over the last ``sample_window_s`` of each countdown when set, :func:`pose_readings`), applies
   the calibration to every frame, smooths the rotations as the live app does
   (``config.smoothing``, :func:`smooth_frames`) and runs the foot-anchored solver (Eq. 9-10);
5. :func:`export_files` writes BVH and pose CSV; :func:`evaluate` scores against a truth motion.
"""

from __future__ import annotations

import itertools
import json
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imumocap.bones import BONES, N_BONES
from imumocap.calibration.calibrate import Calibration, calibrate
from imumocap.calibration.params import CalibrationParams
from imumocap.calibration.smoothing import RotationSmoother
from imumocap.config import Config
from imumocap.errors import ImuMocapError, RecordingError
from imumocap.geometry import quat
from imumocap.io.recording import Recording, RecordingWarning, open_stream
from imumocap.skeleton.model import Skeleton
from imumocap.skeleton.params import SolverParams
from imumocap.skeleton.pose import PoseSequence
from imumocap.skeleton.solver import solve_batch

Array = NDArray[np.float64]
Progress = Callable[[str, int], None]

#: Frame rate used when a recording's own rate cannot be estimated.
DEFAULT_RATE_HZ = 100.0
RESAMPLE_METHODS = ("slerp", "hold")
#: Sample rates of common IMUs and trackers (Hz), preferred when a recording's rate is near one.
COMMON_RATES_HZ = (10, 20, 25, 30, 50, 60, 100, 120, 125, 200, 250, 400, 500, 1000)


class PipelineError(ImuMocapError):
    """A recording that cannot be exported as asked (missing channel, bad times)."""


# --- 1. input --------------------------------------------------------------------------------


def load_stream(path: str | os.PathLike[str]) -> Recording:
    """Read a native recording or a CSV stream; the format is recognised by its content."""
    return open_stream(path)


def bone_channels(rec: Recording, config: Config) -> dict[str, int]:
    """Bone to channel: the recording header's map where it names all ten bones, else config."""
    from_header = {bone: ch for ch, bone in rec.channel_to_bone().items()}
    if all(b in from_header for b in BONES):
        return {b: from_header[b] for b in BONES}
    return {b: int(config.channels[b]) for b in BONES}


# --- 2. calibration instants ----------------------------------------------------------------


def parse_times(text: str) -> list[float]:
    """``"4,8,12"`` -> ``[4.0, 8.0, 12.0]``, with a one-line error for anything else."""
    try:
        times = [float(part) for part in text.split(",")]
    except ValueError:
        raise PipelineError(
            f"--calibration-times: expected comma-separated seconds like 4,8,12, got {text!r}"
        ) from None
    if not all(np.isfinite(times)):
        raise PipelineError(f"--calibration-times: not finite: {text!r}")
    return times


def pose_names(use_bow: bool) -> tuple[str, ...]:
    return ("attention", "tpose", "bow", "attention_final") if use_bow else CALIBRATION_POSES


CALIBRATION_POSES: tuple[str, ...] = ("attention", "tpose", "attention_final")


def calibration_instants(
    rec: Recording,
    params: CalibrationParams,
    override: Sequence[float] | None = None,
) -> tuple[dict[str, float], str]:
    """Pose name -> time (recording seconds) at which each pose was held, and where it came from.

    ``override`` (``--calibration-times``): three times (attention, T-pose, attention again) or,
    with ``params.use_bow``, four (attention, T-pose, bow, attention again). Otherwise the
    recording's first calibration run; otherwise the default wizard schedule, ``countdown_s``
    apart from the first sample.
    """
    names = pose_names(params.use_bow)
    if override is not None:
        if len(override) != len(names):
            raise PipelineError(
                f"--calibration-times: expected {len(names)} times ({', '.join(names)}), "
                f"got {len(override)}"
            )
        times, source = dict(zip(names, (float(t) for t in override), strict=True)), "option"
    else:
        from_events = rec.calibration_times()
        if all(n in from_events for n in names):
            times, source = {n: from_events[n] for n in names}, "events"
        elif "attention" in from_events:  # a wizard run, but not the one configured
            missing = [n for n in names if n not in from_events]
            hint = (
                " (the configuration has calibration.use_bow: true; the recording was made "
                "without the bow)"
                if missing == ["bow"]
                else ""
            )
            raise PipelineError(
                f"the recording's calibration events have no {', '.join(missing)} pose{hint}; "
                "give --calibration-times or a matching --config"
            )
        else:
            t0 = float(np.min(rec.t_s)) if len(rec) else 0.0
            times = {n: t0 + (k + 1) * params.countdown_s for k, n in enumerate(names)}
            source = "default schedule"
    order = [times[n] for n in names]
    if any(b <= a for a, b in itertools.pairwise(order)):
        raise PipelineError(f"calibration times must increase: {', '.join(map(str, order))}")
    lo, hi = float(np.min(rec.t_s)), float(np.max(rec.t_s))
    if order[0] < lo or order[-1] > hi:
        raise PipelineError(
            f"calibration times {order[0]:g}-{order[-1]:g} s fall outside the recording "
            f"({lo:g}-{hi:g} s, {source})"
        )
    return times, source


# --- 3. resampling --------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelStream:
    """One channel's samples in time order: ``t_s (n,)``, ``q (n, 4)``."""

    t_s: Array
    q: Array


def split_channels(rec: Recording, channels: Mapping[str, int]) -> list[ChannelStream]:
    """Each bone's samples (BONES order), sorted by time, duplicates of a time dropped.

    What the recording holds beyond the ten bones' samples in time order is reported with one
    :class:`~imumocap.io.recording.RecordingWarning` per channel, and then dealt with:

    - rows on a channel that no bone uses (not in ``channels``) are **ignored**;
    - rows whose time is earlier than an earlier row's on the same channel (time going back:
      a logger that merged files or a clock step) are **sorted** into place (stable sort, so rows
      of equal time keep their file order; the first of equal times is kept).
    """
    used = {int(ch) for ch in channels.values()}
    present, counts = np.unique(rec.channel, return_counts=True)
    for ch, n in zip(present.tolist(), counts.tolist(), strict=True):
        if ch not in used:
            warnings.warn(
                f"{_rows(n)} on channel {ch}, which no bone uses: ignored",
                RecordingWarning,
                stacklevel=2,
            )
    out = []
    missing = []
    for bone in BONES:
        sel = np.flatnonzero(rec.channel == int(channels[bone]))
        if sel.size == 0:
            missing.append(f"{bone} (channel {channels[bone]})")
            continue
        t = rec.t_s[sel]
        back = int(np.count_nonzero(t[1:] < np.maximum.accumulate(t)[:-1]))
        if back:
            warnings.warn(
                f"{_rows(back)} on channel {channels[bone]} ({bone}) go back in time: sorted",
                RecordingWarning,
                stacklevel=2,
            )
        order = np.argsort(t, kind="stable")
        t, q = t[order], rec.q_ref_sensor[sel][order]
        keep = np.concatenate(([True], np.diff(t) > 0.0))
        out.append(ChannelStream(t[keep], quat.normalize(q[keep])))
    if missing:
        raise PipelineError(f"recording has no samples for {', '.join(missing)}")
    return out


def _rows(n: int) -> str:
    return f"{n} row" if n == 1 else f"{n} rows"


def sample_channel(stream: ChannelStream, t_s: Array, method: str = "slerp") -> Array:
    """The channel's orientation at times ``t_s (F,)``: ``(F, 4)``.

    ``slerp`` interpolates between the samples before and after each time; ``hold`` takes the
    latest sample at or before it (what the live app shows). Before the first sample both hold
    the first sample.
    """
    t, q = stream.t_s, stream.q
    if t.shape[0] == 1:
        return np.repeat(q, t_s.shape[0], axis=0)
    i = np.searchsorted(t, t_s, side="right") - 1
    if method == "hold":
        return q[np.clip(i, 0, t.shape[0] - 1)]
    i = np.clip(i, 0, t.shape[0] - 2)
    u = np.clip((t_s - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0)
    return quat.slerp(q[i], q[i + 1], u)


def estimate_rate_hz(streams: Sequence[ChannelStream]) -> float:
    """The recording's sample rate: the median of each channel's median sample interval."""
    dts = [float(np.median(np.diff(s.t_s))) for s in streams if s.t_s.shape[0] > 1]
    if not dts:
        return DEFAULT_RATE_HZ
    dt = float(np.median(dts))
    if not dt > 0.0:
        return DEFAULT_RATE_HZ
    rate = 1.0 / dt
    # Time-stamp jitter and dropouts move the median by a percent or so: a rate within 2 % of a
    # common sensor rate is taken as that rate, else within 1 % of a whole number of hertz.
    for common in COMMON_RATES_HZ:
        if abs(rate - common) < 0.02 * common:
            return float(common)
    if abs(rate - round(rate)) < 0.01 * rate:
        rate = float(round(rate))
    return float(np.clip(rate, 1.0, 2000.0))


def frame_clock(streams: Sequence[ChannelStream], rate_hz: float) -> Array:
    """Frame times from the latest first sample to the earliest last sample of all channels."""
    t0 = max(float(s.t_s[0]) for s in streams)
    t1 = min(float(s.t_s[-1]) for s in streams)
    if t1 <= t0:
        raise PipelineError("the channels' sample times do not overlap")
    n = int(np.floor((t1 - t0) * rate_hz + 1e-9)) + 1
    return t0 + np.arange(n) / rate_hz


def resample_channels(streams: Sequence[ChannelStream], t_s: Array, method: str = "slerp") -> Array:
    """Every bone's reading at frame times ``t_s (F,)``: ``(F, 10, 4)``."""
    if method not in RESAMPLE_METHODS:
        raise PipelineError(f"resample method must be one of {RESAMPLE_METHODS}, got {method!r}")
    out = np.empty((t_s.shape[0], N_BONES, 4))
    for b, s in enumerate(streams):
        out[:, b] = sample_channel(s, t_s, method)
    return out


# --- 4. calibrate and solve -------------------------------------------------------------------


@dataclass(frozen=True)
class Solved:
    """What :func:`solve_stream` returns."""

    poses: PoseSequence
    calibration: Calibration
    calibration_times: dict[str, float]
    calibration_source: str
    rate_hz: float
    skeleton: Skeleton


def pose_readings(
    streams: Sequence[ChannelStream],
    times: Mapping[str, float],
    window_s: float = 0.0,
    method: str = "slerp",
) -> dict[str, Array]:
    """Each pose's reading of every bone, ``name -> (10, 4)``, as the wizard takes it.

    ``window_s > 0`` (``calibration.sample_window_s``): per channel the rotation mean of the
    samples in ``(t_pose - window_s, t_pose]`` (:func:`~imumocap.calibration.window_mean`, the
    wizard's average; the latest sample when the window holds none). ``0``: the single reading
    at the pose instant (paper IV.E), resampled with ``method``.
    """
    from imumocap.calibration import window_mean

    w = float(window_s)
    if w > 0.0:
        return {
            n: np.stack([window_mean(s.t_s, s.q, t, w) for s in streams]) for n, t in times.items()
        }
    return {n: resample_channels(streams, np.array([t]), method)[0] for n, t in times.items()}


def solve_stream(
    rec: Recording,
    config: Config,
    skeleton: Skeleton,
    calibration_times: Sequence[float] | None = None,
    rate_hz: float | None = None,
    method: str = "slerp",
    progress: Progress | None = None,
) -> Solved:
    """Calibrate a recording with its pose instants and solve every frame.

    Parameters
    ----------
    rec
        The samples (any channel order, any row order).
    config
        Channel map, calibration parameters and solver parameters.
    skeleton
        Body geometry for the solver.
    calibration_times
        Override of the pose instants (see :func:`calibration_instants`).
    rate_hz
        Frame clock rate; default the recording's own sample rate.
    method
        ``slerp`` or ``hold`` (see :func:`sample_channel`).
    progress
        ``progress(stage, n)`` after each step (for progress bars).

    Notes
    -----
    The calibrated rotations are smoothed by ``config.smoothing`` before the solver, frame by
    frame as the live app does (:func:`smooth_frames`; ``method: none`` leaves them untouched).
    Unmapped channels and rows out of time order are reported as warnings
    (:func:`split_channels`).
    """
    if len(rec) == 0:
        raise PipelineError("recording has no samples")
    params = config.calibration
    times, source = calibration_instants(rec, params, calibration_times)
    streams = split_channels(rec, bone_channels(rec, config))
    if rate_hz is not None:
        rate = float(rate_hz)
    elif isinstance(rec.header.get("sample_rate_hz"), (int, float)):
        rate = float(rec.header["sample_rate_hz"])
    else:
        rate = estimate_rate_hz(streams)
    if not (np.isfinite(rate) and 1.0 <= rate <= 2000.0):
        raise PipelineError(f"frame rate must be within 1-2000 Hz, got {rate_hz!r}")
    readings = pose_readings(streams, times, params.sample_window_s, method)
    cal = calibrate(
        readings["attention"],
        readings["tpose"],
        readings["attention_final"],
        params,
        q_bow=readings.get("bow"),
    )
    t_frames = frame_clock(streams, rate)
    if progress:
        progress("calibrate", 1)
    q_ref_sensor = np.empty((t_frames.shape[0], N_BONES, 4))
    for b, s in enumerate(streams):
        q_ref_sensor[:, b] = sample_channel(s, t_frames, method)
        if progress:
            progress("resample", 1)
    q_world_bone = quat.normalize(cal.apply(q_ref_sensor))
    del q_ref_sensor
    q_world_bone = smooth_frames(config, t_frames, q_world_bone)
    if progress:
        progress("calibrate", 1)
    poses = solve_batch(
        skeleton, config.solver if config.solver else SolverParams(), t_frames, q_world_bone
    )
    if progress:
        progress("solve", 1)
    return Solved(poses, cal, times, source, rate, skeleton)


def smooth_frames(config: Config, t_s: Array, q_world_bone: Array) -> Array:
    """``config.smoothing`` over calibrated rotations ``(F, 10, 4)`` at frame times ``t_s (F,)``.

    The live loop's smoothing, replayed on the frame clock: one
    :class:`~imumocap.calibration.smoothing.RotationSmoother`, reset at the calibration (the
    pipeline has one, so once, before the first frame), fed every frame in time order with the
    frame time, between :meth:`Calibration.apply` and the solver. With every bone's method
    ``none`` the input array itself is returned (bit-identical to no smoothing).
    """
    smoother = RotationSmoother(config.smoothing)
    if not smoother.enabled:
        return q_world_bone
    smoother.reset()  # a new calibration: restart the filters, as the live app does
    out = np.empty_like(q_world_bone)
    for k in range(t_s.shape[0]):
        out[k] = smoother.update(float(t_s[k]), q_world_bone[k])
    return out


def options_used(config: Config) -> dict[str, Any]:
    """The calibration and solver options that change the result (for reports and the table)."""
    cal = config.calibration
    solver = config.solver if config.solver else SolverParams()
    out: dict[str, Any] = {
        "calibration": {
            "initial_offset": cal.initial_offset,
            "heading_reference": cal.heading_reference,
            "heading_pose": cal.heading_pose,
            "use_bow": bool(cal.use_bow),
            "sample_window_s": float(cal.sample_window_s),
        },
        "solver": {"contact": solver.contact},
    }
    sm = config.smoothing
    if RotationSmoother(sm).enabled:  # shown only when it changes the result
        out["smoothing"] = {"method": sm.method}
        if sm.per_bone:
            out["smoothing"]["per_bone"] = ",".join(f"{b}:{m}" for b, m in sm.per_bone.items())
    if solver.contact == "rocker":
        out["solver"]["rocker_radius_leg_fraction"] = float(solver.rocker_radius_leg_fraction)
        out["solver"]["rocker_forward_offset_m"] = float(solver.rocker_forward_offset_m)
    return out


def options_line(options: Mapping[str, Any]) -> str:
    """One line naming the options of :func:`options_used`, e.g. ``calibration: initial_offset
    mean, ...; solver: contact ankle``."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return f"{v:g}"
        return str(v)

    parts = [
        f"{section}: " + ", ".join(f"{k} {fmt(v)}" for k, v in values.items())
        for section, values in options.items()
    ]
    return "; ".join(parts)


# --- 5. outputs -----------------------------------------------------------------------------


def export_files(
    solved: Solved,
    bvh_path: str | os.PathLike[str] | None = None,
    csv_path: str | os.PathLike[str] | None = None,
    units: str = "m",
    progress: Callable[[int], None] | None = None,
) -> list[Path]:
    """Write the BVH and/or pose CSV of a solved stream; returns the paths written."""
    from imumocap.io.bvh import write_bvh
    from imumocap.io.posecsv import write_pose_csv

    written = []
    if bvh_path is not None:
        written.append(
            write_bvh(
                bvh_path,
                solved.poses,
                solved.skeleton.rest_joints(),
                frame_time_s=1.0 / solved.rate_hz,
                units=units,
                progress=progress,
            )
        )
    if csv_path is not None:
        written.append(write_pose_csv(csv_path, solved.poses))
    return written


def load_skeleton(path: str | os.PathLike[str] | None, config: Config) -> Skeleton:
    """``--skeleton FILE``: a YAML mapping of body dimensions (the config's ``body`` section, at
    the top level or under ``body:``); none: the config's body."""
    from imumocap import config as config_mod
    from imumocap.skeleton.model import BodyParams

    if path is None:
        return Skeleton.from_body(config.body)
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ImuMocapError(f"{p}: no such skeleton file") from None
    except (OSError, yaml.YAMLError) as e:
        raise ImuMocapError(f"{p}: cannot read skeleton file: {e}") from None
    if isinstance(data, Mapping) and "body" in data:
        data = data["body"]
    if not isinstance(data, Mapping):
        raise ImuMocapError(f"{p}: a skeleton file is a mapping of body dimensions (height_m: ...)")
    body = config_mod.from_mapping(BodyParams, data, str(p))
    return Skeleton.from_body(body)


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented JSON (atomically)."""
    out = Path(path)
    tmp = out.with_name(out.name + ".tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n", encoding="utf-8")
        os.replace(tmp, out)
    except OSError as e:
        raise ImuMocapError(f"cannot write {out}: {e.strerror or e}") from e
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# --- evaluation -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Evaluation:
    """What :func:`evaluate` returns: the report and the matched sequences (for plots)."""

    report: dict[str, Any]
    estimate: PoseSequence
    truth: PoseSequence
    solved: Solved


def truth_sequence(truth: Any, skeleton: Skeleton, t_s: Array) -> PoseSequence:
    """The truth motion at frame times ``t_s``: rotations by slerp, root linearly, joints by
    forward kinematics of ``skeleton`` (Eq. 9), planted = the lower ankle."""
    from imumocap.bones import JOINT_INDEX
    from imumocap.eval.simulate import sample_motion, sample_positions
    from imumocap.skeleton.solver import forward_kinematics

    q = sample_motion(truth.t_s, truth.q_world_bone, t_s)
    p_root = sample_positions(truth.t_s, truth.p_world_root, t_s)
    p_joint = forward_kinematics(skeleton, q, p_root)
    z_l = p_joint[:, JOINT_INDEX["ankle_l"], 2]
    z_r = p_joint[:, JOINT_INDEX["ankle_r"], 2]
    planted = np.where(z_r < z_l, 1, 0).astype(np.int8)
    return PoseSequence(np.asarray(t_s, dtype=np.float64), q, p_joint, planted)


def evaluate(
    rec: Recording,
    truth: Any,
    config: Config,
    skeleton: Skeleton,
    calibration_times: Sequence[float] | None = None,
    rate_hz: float | None = None,
    method: str = "slerp",
    progress: Progress | None = None,
) -> Evaluation:
    """Solve ``rec`` and score the frames that fall within ``truth``'s time span.

    ``truth`` has ``t_s (T,)`` on the recording's clock, ``q_world_bone (T, 10, 4)`` and
    ``p_world_root (T, 3)`` in the player's frame (what a perfect calibration recovers).
    """
    from imumocap.eval.metrics import summarize

    solved = solve_stream(rec, config, skeleton, calibration_times, rate_hz, method, progress)
    ps = solved.poses
    t0, t1 = float(truth.t_s[0]), float(truth.t_s[-1])
    sel = np.flatnonzero((ps.t_s >= t0 - 1e-9) & (ps.t_s <= t1 + 1e-9))
    if sel.size < 4:
        raise PipelineError(
            f"the recording ({ps.t_s[0]:.2f}-{ps.t_s[-1]:.2f} s) does not cover the truth motion "
            f"({t0:.2f}-{t1:.2f} s)"
        )
    est = PoseSequence(ps.t_s[sel], ps.q_world_bone[sel], ps.p_world_joint[sel], ps.planted[sel])
    true_seq = truth_sequence(truth, skeleton, est.t_s)
    solver = config.solver if config.solver else SolverParams()
    report = summarize(
        est, true_seq, fps=solved.rate_hz, game=config.game, solver=solver, skeleton=skeleton
    )
    report["calibration"] = {
        "times_s": solved.calibration_times,
        "source": solved.calibration_source,
        "heading_source": list(solved.calibration.heading_source),
        "drift_angle_deg": np.degrees(solved.calibration.drift_angle_rad).tolist(),
    }
    report["options"] = options_used(config)
    report["truth_span_s"] = [t0, t1]
    if progress:
        progress("evaluate", 1)
    return Evaluation(report, est, true_seq, solved)


def plot_errors(ev: Evaluation, path: str | os.PathLike[str], title: str = "") -> Path:
    """A PNG of orientation error per bone and joint position error over time (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from imumocap.eval.metrics import joint_position_error_m, orientation_error_deg

    t = ev.estimate.t_s - ev.estimate.t_s[0]
    ori = orientation_error_deg(ev.estimate.q_world_bone, ev.truth.q_world_bone)
    jpe = 100.0 * joint_position_error_m(ev.estimate.p_world_joint, ev.truth.p_world_joint)
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for i, b in enumerate(BONES):
        ax0.plot(t, ori[:, i], lw=0.9, label=b)
    ax0.plot(t, ori.mean(axis=1), color="k", lw=2.0, label="mean")
    ax0.set_ylabel("bone orientation error (deg)")
    ax0.legend(ncol=6, fontsize=7, loc="upper right")
    ax0.grid(alpha=0.3)
    ax1.plot(t, jpe[:, 1:].mean(axis=1), color="C0", lw=1.5, label="mean joint (root aligned)")
    ax1.plot(t, jpe[:, 1:].max(axis=1), color="C3", lw=0.8, label="worst joint")
    ax1.set_ylabel("joint position error (cm)")
    ax1.set_xlabel("time since the truth motion starts (s)")
    ax1.legend(fontsize=8, loc="upper right")
    ax1.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    try:
        fig.savefig(out, dpi=100)
    except OSError as e:
        raise ImuMocapError(f"cannot write plot {out}: {e.strerror or e}") from e
    finally:
        plt.close(fig)
    return out


# --- motions and simulation side files ------------------------------------------------------

#: Suffix of the side file ``imumocap simulate`` writes next to its output.
TRUTH_SUFFIX = ".truth.json"


@dataclass(frozen=True)
class TruthSource:
    """A loaded truth motion and the skeleton with its proportions."""

    motion: Any
    skeleton: Skeleton
    name: str


def load_motion(spec: str, loop_n: int = 1) -> TruthSource:
    """``MOTION`` of the commands: a shipped clip name (walk, run, kick, punch, jump), a DeepMimic
    clip path, or a BVH written with our bone names; ``loop_n`` repeats a cyclic clip."""
    from imumocap.motion import deepmimic

    if not isinstance(loop_n, int) or loop_n < 1:
        raise PipelineError(f"--loop must be a positive whole number, got {loop_n!r}")
    p = Path(spec)
    if p.suffix.lower() == ".bvh":
        from imumocap.io.bvh import read_bvh_motion

        motion, skeleton = read_bvh_motion(p)
        if loop_n > 1:
            raise PipelineError("--loop works on cyclic DeepMimic clips, not on BVH files")
        return TruthSource(motion, skeleton, p.stem)
    if spec in deepmimic.SHIPPED_CLIPS and not p.exists():
        path = deepmimic.shipped_clip(spec)
    elif p.exists():
        path = p
    else:
        raise PipelineError(
            f"motion {spec!r}: no such file and not a shipped clip "
            f"({', '.join(deepmimic.SHIPPED_CLIPS)})"
        )
    clip = deepmimic.load_deepmimic(path)
    if loop_n > 1:
        clip = deepmimic.loop(clip, loop_n)
    return TruthSource(clip, deepmimic.skeleton_from_rig(), clip.name or p.stem)


def truth_side_file(rec_path: str | os.PathLike[str]) -> Path:
    return Path(str(rec_path) + TRUTH_SUFFIX)


def read_truth_side_file(rec_path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The side file of a simulated recording, or ``None`` when there is none."""
    p = truth_side_file(rec_path)
    if not p.exists():
        return None
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise PipelineError(f"{p}: unreadable truth side file: {e}") from None
    if not isinstance(data, dict) or "motion_start_s" not in data:
        raise PipelineError(f"{p}: not a truth side file (no motion_start_s)")
    return data


def default_motion_start_s(rec: Recording, params: CalibrationParams) -> float:
    """Where the default simulation puts the motion: the last pose instant plus the default
    reaction and transition times of :class:`~imumocap.eval.simulate.ErrorModel`."""
    from imumocap.eval.simulate import ErrorModel

    times, _ = calibration_instants(rec, params)
    m = ErrorModel()
    return max(times.values()) + m.react_s + m.transition_s


def shifted_truth(motion: Any, start_s: float) -> Any:
    """``motion`` with its clock moved so that its first frame is at ``start_s``."""
    from imumocap.eval.simulate import TruthMotion

    t = np.asarray(motion.t_s, dtype=np.float64)
    return TruthMotion(t - t[0] + float(start_s), motion.q_world_bone, motion.p_world_root)


# --- the commands' jobs (top-level functions, so worker processes can run them) -------------


def check_recordings(paths: list[str]) -> None:
    """One-line error for the first of ``paths`` that is not a file (before any work starts)."""
    for r in paths:
        if not Path(r).is_file():
            raise RecordingError(f"{r}: no such recording")


def output_paths(
    recs: list[str], target: str | None, suffix: str, keep_extension: bool = False
) -> list[str | None]:
    """Where each recording's output goes: ``target`` itself for a single recording (unless it
    is a folder), else ``target/<name><suffix>`` with ``<name>`` the recording's file name
    (``keep_extension``) or its stem. Two recordings that would write the same file are an
    error, not a silent overwrite."""
    if target is None:
        return [None] * len(recs)
    t = Path(target)
    if len(recs) == 1 and not t.is_dir():
        if not t.parent.exists():
            raise ImuMocapError(f"{t.parent}: no such directory")
        return [str(t)]
    t.mkdir(parents=True, exist_ok=True)
    names = [Path(r).name if keep_extension else Path(r).stem for r in recs]
    if len(set(names)) != len(names):
        raise ImuMocapError("several recordings share a file name; give them separately")
    return [str(t / (n + suffix)) for n in names]


def run_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    n_workers: int,
    label: str,
    on_done: Callable[[Any, Any], None] | None = None,
) -> list[Any]:
    """Run ``fn`` on each job, in worker processes when there is more than one job and worker.

    A progress bar counts finished jobs (tqdm; hidden when stderr is not a terminal).
    ``on_done(job, result)`` runs in this process as each job finishes (in finishing order), e.g.
    to re-emit the warnings a worker collected.
    """
    from tqdm import tqdm

    workers = n_workers if n_workers > 0 else (os.cpu_count() or 1)
    if len(jobs) <= 1 or workers == 1:
        out = []
        for j in jobs:
            out.append(fn(j))
            if on_done:
                on_done(j, out[-1])
        return out
    from concurrent.futures import ProcessPoolExecutor

    results: list[Any] = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        futures = {pool.submit(fn, j): i for i, j in enumerate(jobs)}
        from concurrent.futures import as_completed

        for fut in tqdm(as_completed(futures), total=len(jobs), desc=label, disable=None):
            i = futures[fut]
            results[i] = fut.result()
            if on_done:
                on_done(jobs[i], results[i])
    return results


def stage_bar(desc: str, total: int, enabled: bool) -> Any:
    """A tqdm bar for the stages of one file (hidden when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", disable=None if enabled else True)
