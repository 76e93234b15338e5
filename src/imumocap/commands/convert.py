"""``imumocap convert``: a native recording to a CSV stream, or a CSV stream to a recording.

The input's format is recognised by its content (a damaged ``.imurec`` reports the recording's
own error); the output's by its extension: ``OUT.csv`` gets the CSV stream format
(``t_s,channel,qw,qx,qy,qz``, plus ``ax..az,gx..gz``, ``seq`` and ``device_t_us`` where the
recording has them), ``OUT.imurec`` the native format. A CSV stream carries no events, so a
recording's calibration and disconnect events are dropped going to CSV (with a warning), and a
recording made from CSV has none. Samples survive .imurec -> CSV -> .imurec bit for bit; a CSV's
times are stored as whole nanoseconds in .imurec, so CSV -> .imurec -> CSV rounds ``t_s`` there.
"""

from __future__ import annotations

import argparse
import os
import warnings
from dataclasses import replace
from pathlib import Path

from imumocap.errors import ConfigError, RecordingError
from imumocap.io.csvstream import write_csv_stream
from imumocap.io.recording import (
    EXTENSION,
    Recording,
    RecordingWarning,
    open_stream,
    write_recording,
)

#: Output extension -> format name.
OUTPUT_FORMATS = {".csv": "csv", EXTENSION: "imurec"}


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    p = sub.add_parser(
        "convert",
        help="convert a recording to a CSV stream or back (format from OUT's extension)",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("input", metavar="IN", help="native recording (.imurec) or CSV stream")
    p.add_argument("output", metavar="OUT", help="file to create: OUT.csv or OUT.imurec")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=run)


def output_format(path: Path) -> str:
    """``"csv"`` or ``"imurec"`` from the output's extension."""
    fmt = OUTPUT_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise ConfigError(
            f"{path}: cannot tell the output format from the extension "
            f"{path.suffix or '(none)'!s}; use .csv (CSV stream) or {EXTENSION} (recording)"
        )
    return fmt


def convert(src: str | os.PathLike[str], dst: str | os.PathLike[str], overwrite: bool) -> str:
    """Convert ``src`` to ``dst``; returns a one-line summary.

    Raises
    ------
    ConfigError
        ``dst`` has neither a ``.csv`` nor a ``.imurec`` extension.
    RecordingError
        ``src`` cannot be read, ``dst`` exists (without ``overwrite``) or cannot be written,
        or both name the same file.
    """
    src_p, dst_p = Path(src), Path(dst)
    fmt = output_format(dst_p)
    if dst_p.exists() and src_p.exists() and os.path.samefile(src_p, dst_p):
        raise RecordingError(f"{dst_p}: IN and OUT are the same file")
    if dst_p.exists() and not overwrite:  # before reading a possibly long input
        raise RecordingError(f"{dst_p}: already exists (refusing to overwrite it)")
    rec = open_stream(src_p)
    if fmt == "csv":
        columns = write_csv_stream(rec, dst_p, overwrite=overwrite)
        dropped = len(rec.events)
        if dropped:
            warnings.warn(
                f"{src_p}: {dropped} event(s) not written to {dst_p.name} "
                "(a CSV stream carries no events)",
                RecordingWarning,
                stacklevel=2,
            )
        return f"converted {src_p} ({len(rec)} samples) to CSV stream {dst_p} ({','.join(columns)})"
    write_recording(_for_native(rec, src_p), dst_p, overwrite=overwrite)
    return f"converted {src_p} ({len(rec)} samples, {len(rec.events)} events) to {dst_p}"


def _for_native(rec: Recording, src: Path) -> Recording:
    """A recording read from a CSV stream gets a header that says where it came from."""
    if rec.header.get("format") == "imumocap-recording":
        return rec
    meta = {"command": "convert", "converted_from": src.name}
    if rec.header.get("columns"):
        meta["csv_columns"] = ",".join(rec.header["columns"])
    return replace(rec, header={"meta": meta})


def run(args: argparse.Namespace) -> int:
    print(convert(args.input, args.output, args.overwrite))
    return 0
