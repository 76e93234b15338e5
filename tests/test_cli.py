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


def test_config_before_the_command_reaches_it(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: 1\nsolver: {planted_epsilon_m: -1}\n")
    rec = tmp_path / "x.csv"
    rec.write_text("t_s,channel,qw,qx,qy,qz\n0.0,13,1,0,0,0\n")
    for argv in (
        ["--config", str(bad), "config"],
        ["--config", str(bad), "export", str(rec), "--csv", str(tmp_path / "o.csv")],
    ):
        assert cli.main(argv) == 2
        assert "solver.planted_epsilon_m" in capsys.readouterr().err


def test_user_warnings_are_one_line(tmp_path, capsys):
    import warnings

    from imumocap.io.recording import RecordingWarning

    def warn(_args):
        warnings.warn("skipped 12 damaged bytes at the end", RecordingWarning, stacklevel=1)
        return 0

    with warnings.catch_warnings():
        warnings.showwarning = cli._one_line_warning
        warn(None)
    err = capsys.readouterr().err
    assert err == "imumocap: warning: skipped 12 damaged bytes at the end\n"
