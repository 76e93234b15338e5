"""``imumocap config``: check a configuration file, or print the effective configuration."""

from __future__ import annotations

import argparse

import yaml

from imumocap import config as config_mod
from imumocap.errors import ImuMocapError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="check a configuration file and print what it resolves to")
    p.add_argument("file", nargs="?", help="YAML file (default: the shipped config)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    given = getattr(args, "global_config", None)
    if args.file and given and args.file != given:
        raise ImuMocapError(f"two configuration files: --config {given} and {args.file}; give one")
    cfg = config_mod.load(args.file or given)
    print(yaml.safe_dump(config_mod.to_mapping(cfg), sort_keys=False), end="")
    return 0
