"""``--help`` is written for a person: no reStructuredText from module docstrings."""

from __future__ import annotations

import argparse
import importlib
import re

import pytest

from manetd import cli
from manetd.testbed import cli as testbed_cli

RST = re.compile(r"``|:(mod|data|class|func|meth|attr):`")


def _sub_help(name: str) -> str:
    _, subs = cli.build_parser()
    importlib.import_module(cli.SUBCOMMANDS[name][0]).add_arguments(subs[name])
    return subs[name].format_help()


def _description(parser: argparse.ArgumentParser) -> str:
    return parser.format_help().split("\n\n")[1]


def test_manetd_help_opens_with_what_it_is_and_says_where_to_go_next() -> None:
    parser, _ = cli.build_parser()
    text = parser.format_help()
    assert not RST.search(text)
    assert _description(parser).startswith("manetd: keep a moving agent connected")
    assert "manetd COMMAND --help" in text


def test_testbed_help_opens_with_what_it_does_and_the_exit_status() -> None:
    parser = testbed_cli.build_parser()
    text = parser.format_help()
    assert not RST.search(text), text
    assert _description(parser).startswith("Run a scenario in network namespaces")
    assert "exit status: 0 report written" in text


@pytest.mark.parametrize("name", sorted(cli.SUBCOMMANDS))
def test_subcommand_help_has_no_rst(name: str) -> None:
    text = _sub_help(name)
    assert not RST.search(text), text
