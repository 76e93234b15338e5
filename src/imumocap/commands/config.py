"""``imumocap config``: check a configuration file, or print the effective configuration."""

from __future__ import annotations

import argparse

import yaml

from imumocap import config as config_mod


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="check a configuration file and print what it resolves to")
    p.add_argument("file", nargs="?", help="YAML file (default: the shipped config)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    cfg = config_mod.load(args.file or getattr(args, "global_config", None))
    print(yaml.safe_dump(config_mod.to_mapping(cfg), sort_keys=False), end="")
    return 0
