"""Fixtures of the render tests: GL targets with error checks, test poses, a private Xvfb."""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

# The test modules of this folder share render_helpers.py (pytest puts a test file's folder on
# sys.path only when it imports the test module, after this conftest).
sys.path.insert(0, str(Path(__file__).resolve().parent))
from render_helpers import GOLDEN_SIZE, STRIDE_DEG, TPOSE_DEG, pose_from_rotations

from imumocap.errors import RenderError
from imumocap.skeleton.model import BodyParams, Skeleton
from imumocap.skeleton.pose import Pose


@pytest.fixture(scope="session")
def skeleton() -> Skeleton:
    return Skeleton.from_body(BodyParams())


@pytest.fixture(scope="session")
def poses(skeleton: Skeleton) -> dict[str, Pose]:
    return {
        "attention": pose_from_rotations(skeleton, {}),
        "tpose": pose_from_rotations(skeleton, TPOSE_DEG),
        "stride": pose_from_rotations(skeleton, STRIDE_DEG),
    }


# -- GL -----------------------------------------------------------------------------------------


@pytest.fixture
def gl_target() -> Iterator[Callable[..., object]]:
    """Factory of off-screen targets; skips where no EGL/GL exists; checks GL errors.

    Every target made is checked for a pending GL error when made and again at teardown (a
    failing check names the error), then released.
    """
    from imumocap.render.context import create_offscreen

    made = []

    def make(width: int = GOLDEN_SIZE[0], height: int = GOLDEN_SIZE[1], samples: int = 4):
        try:
            target = create_offscreen(width, height, samples, software_samples=None)
        except RenderError as e:
            pytest.skip(f"no OpenGL context: {e}")
        assert target.gl_error() == "GL_NO_ERROR"
        made.append(target)
        return target

    yield make
    errors = [t.gl_error() for t in made]
    for t in made:
        t.release()
    assert errors == ["GL_NO_ERROR"] * len(errors)


# -- Xvfb ---------------------------------------------------------------------------------------


@pytest.fixture
def xvfb_display(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """Start a private Xvfb on a free display number, wait for its socket and point DISPLAY
    at it; skip without Xvfb. The server is stopped at teardown."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (Debian package xvfb)")
    # -displayfd: Xvfb picks a free display number itself and writes it to the pipe once it
    # accepts connections, so parallel test runs cannot race for the same number.
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [exe, "-displayfd", str(write_fd), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        pass_fds=(write_fd,),
    )
    os.close(write_fd)
    number = None
    try:
        ready, _, _ = select.select([read_fd], [], [], 10.0)
        if ready:
            text = os.read(read_fd, 64).decode().strip()
            number = int(text) if text.isdigit() else None
    finally:
        os.close(read_fd)
    sock = Path(f"/tmp/.X11-unix/X{number}")
    deadline = time.monotonic() + 5.0
    while number is not None and not sock.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    if number is None or proc.poll() is not None or not sock.exists():
        proc.kill()
        proc.wait()
        pytest.skip("Xvfb did not start")
    monkeypatch.setenv("DISPLAY", f":{number}")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    try:
        yield f":{number}"
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
