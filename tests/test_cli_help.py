"""Help that a stranger can use (#14 item 6), for every sub-command, present and future.

Every sub-command has a description paragraph and an example; every option says
what it does, shows its default (and unit) when it has one, and explains each of
its fixed choices; options that share a name share a meaning.
"""

from __future__ import annotations

import argparse
import re

import pytest

from pso_mission.cli import build_parser, main


def _commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


COMMANDS = _commands()


def _options(command):
    return [a for a in COMMANDS[command]._actions if a.option_strings and a.dest != "help"]


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_has_a_description_and_an_example(command, capsys):
    parser = COMMANDS[command]
    assert parser.description and len(parser.description) > 60, f"{command} has no description paragraph"
    assert re.search(r"^examples?:$", parser.description, re.M), f"{command} has no 'example:' block"
    examples = [line.strip() for line in parser.description.splitlines() if line.startswith("  pso-mission ")]
    assert any(line.startswith(f"pso-mission {command}") for line in examples)
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0 and "example" in capsys.readouterr().out


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_option_says_what_it_does_its_default_and_its_choices(command):
    for action in _options(command):
        name = action.option_strings[-1]
        text = action.help or ""
        assert len(text) > 10, f"{command} {name} has no help"
        if action.default not in (None, False, argparse.SUPPRESS) and not isinstance(action, argparse._VersionAction):
            assert "default" in text, f"{command} {name} does not show its default {action.default!r}"
            shown = f"{action.default:g}" if isinstance(action.default, float) else str(action.default)
            assert shown.lower() in text.lower(), f"{command} {name}: default {shown} not in {text!r}"
        assert "(default default)" not in text
        for choice in action.choices or ():
            assert str(choice) in text, f"{command} {name}: choice {choice!r} not explained in {text!r}"


#: Options several commands have, and the one thing each means everywhere.
SHARED_MEANINGS = {
    "--connect": "where",
    "--baud": "baud",
    "--connect-timeout": "heartbeat",
    "--json": "JSON",
    "--home": "position",
    "--user": "user",
    "--scenario": "scenario",
    "--seed": "seed",
    "--autopilot": "px4",
    "--speed": "m/s",
    "--fence": "fence",
    "--retries": "attempts",
    "--mavsdk-log": "MAVSDK",
    "--timeout": "upload",
    "--terrain": "from a DEM",
}


def test_options_that_share_a_name_share_a_meaning():
    seen: dict[str, list[tuple[str, str]]] = {}
    for command in COMMANDS:
        for action in _options(command):
            for name in action.option_strings:
                seen.setdefault(name, []).append((command, action.help or ""))
    assert "--tolerance" not in {n for n, uses in seen.items() if len(uses) > 1}
    for name, uses in seen.items():
        if len(uses) < 2 or name in ("--out", "--report", "--planner", "--time-limit"):
            continue
        assert name in SHARED_MEANINGS, f"{name} is used by {[c for c, _ in uses]}: give it one meaning and list it here"
        for command, text in uses:
            assert SHARED_MEANINGS[name].lower() in text.lower(), f"{command} {name}: {text!r}"
