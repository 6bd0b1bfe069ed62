"""Every option of every command says what it is, with its unit (issue 15 item 8)."""

import argparse

import pytest

from rollers.cli import build_parser


def _commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_option_has_help(name):
    missing = [
        action.option_strings or [action.dest]
        for action in _commands()[name]._actions
        if not isinstance(action, argparse._HelpAction) and not action.help
    ]
    assert not missing, f"rollers {name}: options without help {missing}"


def test_simulate_metavars_name_their_quantity():
    text = _commands()["simulate"].format_usage()
    assert "--B B_L_V0" in text and "--b B_OVER_L" in text  # was "B" for both


def test_track_help_gives_units():
    text = _commands()["track"].format_help()
    for phrase in ("um/px", "frames per second", "in px", "um/s", "-q, --quiet"):
        assert phrase in text, phrase


def test_a_warning_from_deep_in_a_command_is_one_line_naming_the_command(monkeypatch, capsys):
    import warnings

    import rollers.cli as cli

    def command(args):
        warnings.warn("the ensemble drift makes 14% of the MSD", UserWarning, stacklevel=2)
        return 0

    parser = argparse.ArgumentParser(prog="rollers")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("run").set_defaults(func=command)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        before = warnings.showwarning
        assert cli.main(["run"]) == 0
        assert warnings.showwarning is before  # restored for the caller of main()
    err = capsys.readouterr().err
    assert err == "rollers run: warning: the ensemble drift makes 14% of the MSD\n"
