"""Byte transports: every port is opened by a pyserial URL.

``serial.serial_for_url`` covers real ports (``/dev/ttyACM0``, ``COM3``), ``socket://host:port``,
``rfc2217://``, ``loop://`` and, once this module is imported, ``yostsim://`` (the in-process
3-Space simulator, :mod:`imumocap.sensors.protocol_yostsim`). Failures become one-line
:class:`~imumocap.errors.DeviceError` messages.
"""

from __future__ import annotations

import os

import serial

from imumocap.errors import DeviceError

#: Package searched by pyserial for ``protocol_<scheme>`` modules (``yostsim://``).
HANDLER_PACKAGE = "imumocap.sensors"
#: Read timeout of reader threads: how often a blocked read comes back to check for ``stop()``.
READ_TIMEOUT_S = 0.1
#: A write that cannot finish in this long fails (a wedged port must not hang a reader).
WRITE_TIMEOUT_S = 1.0


def register_url_handlers() -> None:
    """Make ``yostsim://`` known to ``serial.serial_for_url`` (idempotent)."""
    if HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(HANDLER_PACKAGE)


register_url_handlers()


def one_line(exc: BaseException) -> str:
    """An exception's message on one line.

    pyserial nests the OS error in its message ("[Errno 2] could not open port X: [Errno 2] No
    such file or directory: 'X'"); where the OS error number is known, its text alone is clearer.
    """
    err = getattr(exc, "errno", None)
    if isinstance(err, int) and err > 0:
        return os.strerror(err)
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def open_port(
    url: str, baudrate: int = 115200, timeout: float | None = READ_TIMEOUT_S
) -> serial.SerialBase:
    """Open ``url`` (device path or pyserial URL) and return the open port.

    Raises
    ------
    DeviceError
        With one line naming the URL and the reason (missing device, permission, bad URL).
    """
    if not url:
        raise DeviceError("no port given (empty url)")
    try:
        return serial.serial_for_url(
            url, baudrate=baudrate, timeout=timeout, write_timeout=WRITE_TIMEOUT_S
        )
    except (serial.SerialException, ValueError, OSError) as e:
        raise DeviceError(f"cannot open {url}: {one_line(e)}") from e
