"""``imumocap run`` (also plain ``imumocap``): the desktop app.

Opens a window on the configured source (by default the built-in demo performer, so it runs with
no hardware), runs the calibration wizard (attention, modified T-pose, attention, 4 s countdowns)
and then tracks: the avatar walks and the laser-target game starts. Keys: C recalibrate, Y
heading-only recalibration, V camera, R record, P pause, H help, F12/S screenshot, Esc quit; drag
with the left mouse button to orbit, scroll to zoom.

On a machine without a display it says so in one line and names the headless command.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path
from typing import Any

from imumocap import config as config_mod
from imumocap.errors import ImuMocapError, RenderError

#: Frames rendered before ``--screenshot`` saves (the wizard's countdown is on screen by then).
SCREENSHOT_FRAMES = 30


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    p = sub.add_parser(
        "run",
        help="the desktop app: live avatar and laser-target game (default command)",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--config", metavar="FILE", help="configuration file")
    p.add_argument(
        "--source",
        metavar="demo|ports|slimevr|REC",
        help="demo performer, the configured ports, SlimeVR trackers, or a recording to play live "
        "(default: sensors.source)",
    )
    p.add_argument("--fullscreen", action="store_true", help="full screen on the main monitor")
    p.add_argument("--width", type=int, metavar="W", help="window width (default render.width)")
    p.add_argument("--height", type=int, metavar="H", help="window height (default render.height)")
    p.add_argument(
        "--camera",
        choices=("third_person", "first_person", "orbit"),
        help="initial camera (default render.camera)",
    )
    p.add_argument(
        "--screenshot",
        metavar="PNG",
        help=f"render --frames frames (default {SCREENSHOT_FRAMES}), save the last one and exit",
    )
    p.add_argument(
        "--frames", type=int, default=SCREENSHOT_FRAMES, metavar="N", help=argparse.SUPPRESS
    )
    p.add_argument("--record", metavar="OUT", help="record the whole session to OUT (.imurec)")
    p.add_argument(
        "--record-dir",
        metavar="DIR",
        default=".",
        help="folder for recordings and screenshots started with R / F12 (default: here)",
    )
    p.set_defaults(func=run)


def _no_display_error(detail: str) -> RenderError:
    from imumocap.render.context import HEADLESS_HINT

    return RenderError(f"{detail}; {HEADLESS_HINT}")


def open_window(
    width: int,
    height: int,
    *,
    vsync: bool = True,
    samples: int = 4,
    software_samples: int | None = 0,
    fullscreen: bool = False,
) -> Any:
    """A glfw window target, or a one-line :class:`RenderError` naming the headless command.

    GLFW's own error reporting is silenced first, so a failed display connection becomes our one
    line instead of a warning with a stack.
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise _no_display_error("no display (neither DISPLAY nor WAYLAND_DISPLAY is set)")
    try:
        import glfw
    except ImportError as e:  # pragma: no cover - a dependency
        raise _no_display_error(f"glfw is not installed ({e})") from None
    glfw.ERROR_REPORTING = "ignore"
    from imumocap.render.context import create_window

    try:
        target = create_window(
            width, height, "imumocap", vsync=vsync, samples=samples,
            software_samples=software_samples,
        )  # fmt: skip
    except RenderError:
        raise
    except Exception as e:  # any driver or glfw failure: one line, no traceback
        raise _no_display_error(f"cannot open a window ({str(e).splitlines()[0]})") from e
    if fullscreen:
        monitor = glfw.get_primary_monitor()
        mode = glfw.get_video_mode(monitor) if monitor else None
        if mode is not None:
            glfw.set_window_monitor(
                target.window, monitor, 0, 0, mode.size.width, mode.size.height, mode.refresh_rate
            )
    return target


def open_source(spec: str, cfg: config_mod.Config, clock: Any) -> tuple[Any, dict[str, Any]]:
    """The sample source named by ``--source`` and the App keyword arguments it needs.

    ``demo``: the demo performer; ``ports``: the configured ports (plus SlimeVR trackers when
    ``sensors.slimevr.enabled``), ``slimevr``: SlimeVR trackers only (both started here);
    anything else is a recording file, played live through :func:`~imumocap.commands.replay.plan_replay`.
    """
    from imumocap.app import demo_source

    if spec == "demo":
        return demo_source(cfg, clock), {}
    if spec in ("ports", "slimevr"):
        from imumocap.sensors.slimevr import hardware_source

        params = dataclasses.replace(cfg.sensors, source=spec)  # type: ignore[arg-type]
        return hardware_source(params, cfg.channels).start(), {"pump_source": False}
    path = Path(spec)
    if not path.exists():
        raise ImuMocapError(f"--source {spec}: not demo, ports or slimevr, and no such recording")
    from imumocap.commands.replay import plan_replay
    from imumocap.eval import pipeline

    plan = plan_replay(pipeline.load_stream(path), cfg, clock)
    return plan.source, {
        "config": plan.config,
        "schedule": plan.schedule,
        "calibration": plan.calibration,
        "start_wizard": False,
    }


def run(args: argparse.Namespace) -> int:
    from imumocap.app import App
    from imumocap.clock import MonotonicClock

    cfg = config_mod.load(args.config)
    width = args.width or cfg.render.width
    height = args.height or cfg.render.height
    if args.frames < 1:
        raise ImuMocapError(f"--frames must be 1 or more, got {args.frames}")
    record_dir = Path(args.record_dir)
    if not record_dir.is_dir():
        raise ImuMocapError(f"--record-dir {record_dir}: no such folder")
    # The window first: without a display nothing else is worth starting.
    target = open_window(
        width, height, vsync=cfg.render.vsync, samples=cfg.render.samples,
        software_samples=cfg.render.software_samples, fullscreen=args.fullscreen,
    )  # fmt: skip
    clock = MonotonicClock()
    source = None
    try:
        source, extra = open_source(args.source or cfg.sensors.source, cfg, clock)
        app_cfg = extra.pop("config", cfg)
        app = App(app_cfg, source, target, clock, record_dir=record_dir, camera=args.camera,
                  **extra)  # fmt: skip
        with app:
            if args.record:
                app.start_recording(args.record)
            shown = 0
            frames = 0
            while app.running:
                app.frame()
                frames += 1
                for msg in app.messages[shown:]:
                    print(msg, file=sys.stderr)
                shown = len(app.messages)
                if target.should_close:
                    break
                if args.screenshot and frames >= args.frames:
                    out = target.save_png(args.screenshot)
                    print(f"saved {out} after {frames} frames")
                    break
            app.stop_recording()
            for msg in app.messages[shown:]:
                print(msg, file=sys.stderr)
    finally:
        if source is not None:
            source.stop()
        target.release()
    return 0
