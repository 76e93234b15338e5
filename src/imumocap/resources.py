"""Where the shipped shaders, configuration and data live.

An installed wheel carries ``shaders/`` and ``config/`` inside the package (``imumocap/_data``);
a source checkout (editable install) finds them at the repository's top level.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_path(kind: str) -> Path:
    """Folder of shipped files of ``kind`` ("shaders" or "config")."""
    inside = _PACKAGE / "_data" / kind
    if inside.is_dir():
        return inside
    checkout = _PACKAGE.parent.parent / kind
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"imumocap installation is missing its {kind}/ folder")


def package_data(*parts: str) -> Path:
    """A file shipped inside the package itself (``src/imumocap/data/...``)."""
    return _PACKAGE.joinpath("data", *parts)
