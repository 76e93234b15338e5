"""Headless pipeline: simulated suit in, calibrated and solved poses out, scored against truth."""

from __future__ import annotations

import pytest

from imumocap.bones import BONE_INDEX
from imumocap.config import Config
from imumocap.errors import ImuMocapError
from imumocap.eval import pipeline
from imumocap.eval.simulate import ErrorModel, simulate
from imumocap.io.recording import Recording, RecordingWarning
from imumocap.motion.deepmimic import load_deepmimic, loop, shipped_clip, skeleton_from_rig


@pytest.fixture(scope="module")
def walk():
    return loop(load_deepmimic(shipped_clip("walk")), 3)


@pytest.fixture(scope="module")
def rig():
    return skeleton_from_rig()


def _eval(motion, rig, model, **kw):
    sim = simulate(motion, model)
    ev = pipeline.evaluate(sim.to_recording(), sim.truth, Config(), rig, **kw)
    return ev.report


def _ori(report, bone=None):
    o = report["orientation_deg"]
    return o["all"]["mean"] if bone is None else o["per_bone"][bone]["mean"]


def test_every_error_off_gives_near_zero_error(walk, rig):
    r = _eval(walk, rig, ErrorModel.off())
    assert r["orientation_deg"]["all"]["max"] <= 0.1
    assert r["joint_position_cm"]["mean"] <= 0.1  # 1 mm
    assert max(r["joint_position_cm"]["per_joint_mean"].values()) <= 0.1
    assert r["foot_slide_mm_per_frame"]["planted"]["mean_mm"] <= 1e-6
    assert r["calibration"]["source"] == "events"


def test_every_error_off_also_without_events(walk, rig):
    """A CSV stream has no events: the default 4/8/12 s schedule finds the same poses."""
    sim = simulate(walk, ErrorModel.off())
    rec = sim.to_recording()
    rec = Recording.from_arrays(rec.t_s, rec.channel, rec.q_ref_sensor)
    ev = pipeline.evaluate(rec, sim.truth, Config(), rig)
    assert ev.report["calibration"]["source"] == "default schedule"
    assert ev.report["orientation_deg"]["all"]["max"] <= 0.1


@pytest.mark.parametrize(
    "field",
    ["mounting_max_deg", "player_yaw_max_deg", "random_heading_shared", "channel_phase"],
)
def test_what_calibration_removes_stays_removed(walk, rig, field):
    """Mounting, a player off square, shared headings and asynchronous sensors: the paper's
    calibration (Eq. 2-8) cancels them exactly (up to interpolation)."""
    kw = {
        "mounting_max_deg": {"mounting_max_deg": 30.0},
        "player_yaw_max_deg": {"player_yaw_max_deg": 5.0},
        "random_heading_shared": {"random_heading": True, "pelvis_shares_torso_heading": True},
        "channel_phase": {"channel_phase": True},
    }[field]
    r = _eval(walk, rig, ErrorModel.off(seed=5, **kw))
    assert _ori(r) <= 0.1
    assert r["joint_position_cm"]["mean"] <= 0.1


def test_independent_pelvis_heading_raises_pelvis_error_only(walk, rig):
    """Paper IV.D: the pelvis takes the torso's heading; with its own reference it is wrong."""
    r = _eval(walk, rig, ErrorModel.off(random_heading=True, seed=1))
    assert _ori(r, "pelvis") > 1.0
    others = [b for b in BONE_INDEX if b != "pelvis"]
    assert max(_ori(r, b) for b in others) <= 0.1


def test_noise_raises_orientation_error_and_jitter(walk, rig):
    off = _eval(walk, rig, ErrorModel.off())
    r = _eval(walk, rig, ErrorModel.off(noise_rms_deg=0.5))
    assert 0.2 < _ori(r) < 1.0
    assert r["jitter_m_s3"]["estimate"] > 3.0 * off["jitter_m_s3"]["estimate"]


def test_pose_errors_raise_orientation_and_position_error(walk, rig):
    r = _eval(walk, rig, ErrorModel.off(pose_error_max_deg=5.0))
    assert 1.0 < _ori(r) < 6.0
    assert r["joint_position_cm"]["mean"] > 0.5


def test_drift_raises_error_late_more_than_early(walk, rig):
    sim = simulate(walk, ErrorModel.off(drift_bias_deg_per_min=30.0))
    ev = pipeline.evaluate(sim.to_recording(), sim.truth, Config(), rig)
    from imumocap.eval.metrics import orientation_error_deg

    err = orientation_error_deg(ev.estimate.q_world_bone, ev.truth.q_world_bone).mean(axis=1)
    assert err[-20:].mean() > err[:20].mean() > 0.0


def test_jitter_and_dropouts_raise_error_a_little(walk, rig):
    for kw in ({"jitter_ms": 2.0}, {"dropout_fraction": 0.05}):
        r = _eval(walk, rig, ErrorModel.off(**kw))
        assert 0.001 < _ori(r) < 0.5, kw


def test_hold_resampling_lags_slerp(walk, rig):
    model = ErrorModel.off(channel_phase=True)
    slerp = _eval(walk, rig, model)
    hold = _eval(walk, rig, model, method="hold")
    assert _ori(hold) > _ori(slerp) + 0.1


def test_calibration_instants_sources(walk):
    sim = simulate(walk, ErrorModel.off())
    rec = sim.to_recording()
    params = Config().calibration
    assert pipeline.calibration_instants(rec, params)[1] == "events"
    t, src = pipeline.calibration_instants(rec, params, [4.5, 8.5, 12.5])
    assert src == "option" and t["tpose"] == 8.5
    with pytest.raises(ImuMocapError, match="expected 3 times"):
        pipeline.calibration_instants(rec, params, [1.0, 2.0])
    with pytest.raises(ImuMocapError, match="increase"):
        pipeline.calibration_instants(rec, params, [8.0, 4.0, 12.0])
    with pytest.raises(ImuMocapError, match="outside"):
        pipeline.calibration_instants(rec, params, [4.0, 8.0, 1e6])


def test_missing_channel_is_named(walk, rig):
    rec = simulate(walk, ErrorModel.off()).to_recording()
    rec = rec.select(rec.channel != 21)
    with pytest.raises(ImuMocapError, match=r"shin_l \(channel 21\)"):
        pipeline.solve_stream(rec, Config(), rig)


def test_rate_estimate_ignores_jitter(walk):
    sim = simulate(walk, ErrorModel())
    streams = pipeline.split_channels(sim.to_recording(), Config().channels)
    assert pipeline.estimate_rate_hz(streams) == 100.0


def test_parse_times():
    assert pipeline.parse_times("4,8,12") == [4.0, 8.0, 12.0]
    with pytest.raises(ImuMocapError, match="comma-separated"):
        pipeline.parse_times("4;8")


def _wizard_session(params, seed, noise_rms_deg=0.5, t_end_s=14.0, dt=0.01):
    """A wizard run on noisy readings of a still player at 100 Hz: the wizard's calibration
    and the same readings as a recording with the wizard's events."""
    import dataclasses

    import numpy as np

    from imumocap.bones import N_BONES
    from imumocap.calibration.calibrate import ideal_rotations
    from imumocap.calibration.wizard import Wizard
    from imumocap.geometry import quat

    rng = np.random.default_rng(seed)
    q_ref_world = quat.about_z(rng.uniform(0.0, 2.0 * np.pi, N_BONES))
    q_bone_sensor = quat.random(rng, (N_BONES,))
    sigma = np.radians(noise_rms_deg) / np.sqrt(3.0)
    ident = np.tile(quat.IDENTITY, (N_BONES, 1))
    valid = np.ones(N_BONES, dtype=bool)
    wiz = Wizard(params)
    wiz.start(0.0)
    state = wiz.state
    t_log, q_log = [], []
    cal = None
    for k in range(round(t_end_s / dt) + 1):
        t = k * dt
        pose = state.pose
        q_true = (
            ident
            if pose in (None, "attention", "attention_final")
            else ideal_rotations(params, pose)
        )
        noise = quat.from_rotvec(rng.normal(0.0, sigma, (N_BONES, 3)))
        q = quat.multiply(quat.multiply(quat.multiply(q_ref_world, q_true), q_bone_sensor), noise)
        t_log.append(t)
        q_log.append(q)
        state = wiz.update(t, q, valid)
        if state.calibration is not None and cal is None:
            cal = state.calibration
    assert cal is not None
    events = [(t, kind, {"pose": pose}) for kind, pose, t in wiz.pop_events()]
    channels = Config().channels
    from imumocap.bones import BONES

    ch = np.array([channels[b] for b in BONES])
    n = len(t_log)
    rec = Recording.from_arrays(
        np.repeat(np.array(t_log), N_BONES),
        np.tile(ch, n),
        np.concatenate(q_log),
        events=events,
    )
    return cal, rec, dataclasses.replace(Config(), calibration=params)


@pytest.mark.parametrize("initial_offset", ["final", "mean"])
def test_window_readings_give_the_wizards_calibration(rig, initial_offset):
    """``sample_window_s > 0``: the pipeline averages each pose over the same window as the
    wizard (``window_mean`` on each channel's samples), so q0 and the headings match."""
    from imumocap.calibration.params import CalibrationParams
    from imumocap.geometry import quat

    params = CalibrationParams(sample_window_s=0.5, initial_offset=initial_offset)
    cal, rec, cfg = _wizard_session(params, seed=11)
    solved = pipeline.solve_stream(rec, cfg, rig)
    assert solved.calibration_source == "events"
    got = solved.calibration
    quat.assert_quat_close(got.q_ref_sensor_attention, cal.q_ref_sensor_attention, atol_rad=1e-9)
    quat.assert_quat_close(got.q_world_ref, cal.q_world_ref, atol_rad=1e-9)
    # The single reading at the instant (window 0) is a different, noisier q0: the test can fail.
    single = pipeline.solve_stream(
        rec, Config(calibration=CalibrationParams(initial_offset=initial_offset)), rig
    ).calibration
    assert quat.angle_between(single.q_ref_sensor_attention, cal.q_ref_sensor_attention).max() > (
        1e-3
    )


def test_pose_readings_window_zero_is_the_resampled_reading(walk):
    import numpy as np

    sim = simulate(walk, ErrorModel(seed=2))
    streams = pipeline.split_channels(sim.to_recording(), Config().channels)
    times = {"attention": 4.0, "tpose": 8.0}
    got = pipeline.pose_readings(streams, times, 0.0)
    for name, t in times.items():
        np.testing.assert_allclose(
            got[name], pipeline.resample_channels(streams, np.array([t]))[0], atol=0.0
        )


def test_bow_configuration_on_a_recording_without_the_bow_is_a_clear_error(walk, rig):
    import dataclasses

    from imumocap.calibration.params import CalibrationParams

    rec = simulate(walk, ErrorModel.off()).to_recording()
    cfg = dataclasses.replace(Config(), calibration=CalibrationParams(use_bow=True))
    with pytest.raises(ImuMocapError, match=r"no bow pose .*use_bow"):
        pipeline.solve_stream(rec, cfg, rig)
    # times given by hand are taken as given: the calibration then finds no bow in them
    with pytest.raises(ImuMocapError, match="did not rotate between attention and bow"):
        pipeline.solve_stream(rec, cfg, rig, calibration_times=[4.0, 8.0, 10.0, 12.0])


# --- smoothing: the live app's filters on the frame clock -----------------------------------


def _capture_solver_input(monkeypatch):
    """Run the real solver but keep the rotations it was given (the smoothed ones)."""
    seen = {}
    real = pipeline.solve_batch

    def spy(skeleton, params, t_s, q_world_bone):
        seen["t_s"], seen["q"] = t_s, q_world_bone.copy()
        return real(skeleton, params, t_s, q_world_bone)

    monkeypatch.setattr(pipeline, "solve_batch", spy)
    return seen


@pytest.fixture(scope="module")
def noisy_walk_recording(walk):
    return simulate(walk, ErrorModel(seed=5)).to_recording()


def test_smoothing_none_is_bit_identical_to_no_smoothing(noisy_walk_recording, rig, monkeypatch):
    import numpy as np

    rec = noisy_walk_recording
    default = pipeline.solve_stream(rec, Config(), rig)
    monkeypatch.setattr(pipeline, "smooth_frames", lambda _config, _t, q: q)
    without = pipeline.solve_stream(rec, Config(), rig)
    for name in ("t_s", "q_world_bone", "p_world_joint", "planted"):
        assert np.array_equal(getattr(default.poses, name), getattr(without.poses, name)), name
    q = np.ones((3, 10, 4))
    monkeypatch.undo()
    assert pipeline.smooth_frames(Config(), np.arange(3.0), q) is q  # no copy, no filter


@pytest.mark.parametrize("method", ["blend", "one_euro"])
def test_smoothing_equals_the_live_smoother_frame_by_frame(
    noisy_walk_recording, rig, monkeypatch, method
):
    """The pipeline's smoothed rotations are the live loop's: one RotationSmoother, reset at
    the calibration, updated each frame with the frame time, on the calibrated rotations."""
    import dataclasses

    import numpy as np

    from imumocap.calibration.params import SmoothingParams
    from imumocap.calibration.smoothing import RotationSmoother
    from imumocap.skeleton.params import SolverParams
    from imumocap.skeleton.solver import solve_batch

    rec = noisy_walk_recording
    seen = _capture_solver_input(monkeypatch)
    pipeline.solve_stream(rec, Config(), rig)
    t_s, q_calibrated = seen["t_s"], seen["q"]
    cfg = dataclasses.replace(Config(), smoothing=SmoothingParams(method=method))
    solved = pipeline.solve_stream(rec, cfg, rig)
    smoother = RotationSmoother(cfg.smoothing)
    smoother.reset()
    expected = np.stack(
        [smoother.update(float(t), q) for t, q in zip(t_s, q_calibrated, strict=True)]
    )
    np.testing.assert_allclose(seen["q"], expected, rtol=0.0, atol=1e-12)
    assert np.array_equal(seen["t_s"], t_s)
    # and the solver ran on them: the output rotations are the smoothed ones, solved
    ref = solve_batch(rig, SolverParams(), t_s, expected)
    np.testing.assert_allclose(solved.poses.q_world_bone, ref.q_world_bone, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(solved.poses.p_world_joint, ref.p_world_joint, rtol=0, atol=1e-12)
    # the filter did something (the test can fail)
    assert np.abs(expected - q_calibrated).max() > 1e-3


def test_per_bone_smoothing_touches_only_that_bone(noisy_walk_recording, rig, monkeypatch):
    import dataclasses

    import numpy as np

    from imumocap.calibration.params import SmoothingParams

    rec = noisy_walk_recording
    seen = _capture_solver_input(monkeypatch)
    pipeline.solve_stream(rec, Config(), rig)
    raw = seen["q"]
    cfg = dataclasses.replace(Config(), smoothing=SmoothingParams(per_bone={"forearm_r": "blend"}))
    pipeline.solve_stream(rec, cfg, rig)
    fr = BONE_INDEX["forearm_r"]
    others = [i for i in range(10) if i != fr]
    assert np.array_equal(seen["q"][:, others], raw[:, others])
    assert np.abs(seen["q"][:, fr] - raw[:, fr]).max() > 1e-3
    assert pipeline.options_used(cfg)["smoothing"] == {
        "method": "none",
        "per_bone": "forearm_r:blend",
    }
    assert "smoothing" not in pipeline.options_used(Config())


# --- stream warnings: unmapped channels, time going back --------------------------------------


def _with_rows(rec, t_s, channel, q):
    import numpy as np

    return Recording.from_arrays(
        np.concatenate([rec.t_s, t_s]),
        np.concatenate([rec.channel, channel]),
        np.concatenate([rec.q_ref_sensor, q]),
        events=rec.events,
    )


def _streams_equal(a, b):
    import numpy as np

    assert len(a) == len(b)
    for sa, sb in zip(a, b, strict=True):
        assert np.array_equal(sa.t_s, sb.t_s) and np.array_equal(sa.q, sb.q)


def test_rows_on_an_unmapped_channel_are_ignored_with_one_warning(walk):
    import numpy as np

    rec = simulate(walk, ErrorModel(seed=1)).to_recording()
    clean = pipeline.split_channels(rec, Config().channels)
    rng = np.random.default_rng(0)
    q = rng.normal(size=(13, 4))
    damaged = _with_rows(rec, np.linspace(5.0, 6.0, 13), np.array([99] * 12 + [7]), q)
    with pytest.warns(RecordingWarning) as caught:
        got = pipeline.split_channels(damaged, Config().channels)
    msgs = sorted(str(w.message) for w in caught)
    assert msgs == [
        "1 row on channel 7, which no bone uses: ignored",
        "12 rows on channel 99, which no bone uses: ignored",
    ]
    _streams_equal(got, clean)


def test_rows_going_back_in_time_are_sorted_with_one_warning(walk, rig):
    import warnings

    import numpy as np

    rec = simulate(walk, ErrorModel(seed=1)).to_recording()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean recording warns of nothing
        clean = pipeline.split_channels(rec, Config().channels)
    torso = np.flatnonzero(rec.channel == 14)
    order = np.arange(len(rec))
    for k in (100, 500, 900):  # three adjacent swaps: three rows earlier than the row before
        order[[torso[k], torso[k + 1]]] = order[[torso[k + 1], torso[k]]]
    shuffled = rec.select(order)
    with pytest.warns(RecordingWarning) as caught:
        got = pipeline.split_channels(shuffled, Config().channels)
    assert [str(w.message) for w in caught] == [
        "3 rows on channel 14 (torso) go back in time: sorted"
    ]
    _streams_equal(got, clean)
