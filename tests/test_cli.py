"""The command shell: subcommands are discovered, help is plain text, errors are one line."""

from __future__ import annotations

import pytest

from imumocap import cli


def test_every_subcommand_is_registered():
    parser = cli.build_parser()
    names = set(parser._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    assert {
        "run",
        "replay",
        "record",
        "export",
        "simulate",
        "eval",
        "devices",
        "sim",
        "config",
    } <= names


def test_help_shows_no_docstring_markup(capsys):
    parser = cli.build_parser()
    for name, sub in parser._subparsers._group_actions[0].choices.items():  # type: ignore[union-attr]
        text = sub.format_help()
        assert "``" not in text, name
        assert ":class:`" not in text and ":func:`" not in text, name


def test_user_mistake_is_one_line_with_the_error_exit_code(tmp_path, capsys):
    code = cli.main(["export", str(tmp_path / "missing.csv"), "--csv", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert code != 0
    assert err.startswith("imumocap: error: ") and err.count("\n") == 1
    assert "Traceback" not in err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert "imumocap" in capsys.readouterr().out
