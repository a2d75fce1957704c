"""The CLI's surface (issue 24): every flag of every subcommand has help, and every command that
writes figures takes ``--plot`` as a file of any figure format."""

import argparse

import pytest

from factorgraph_ai.cli import build_parser


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("fgai",)):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _walk(child, path + (name,))


COMMANDS = list(_walk(build_parser()))


def _flags_without_help(parser: argparse.ArgumentParser) -> list[str]:
    missing = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction | argparse._VersionAction | argparse._SubParsersAction):
            continue
        if not (action.help and action.help.strip()) or action.help == argparse.SUPPRESS:
            missing.append("/".join(action.option_strings) or action.dest)
    return missing


@pytest.mark.parametrize("path,parser", COMMANDS, ids=[" ".join(p) for p, _ in COMMANDS])
def test_every_flag_has_help(path, parser):
    assert _flags_without_help(parser) == [], f"{' '.join(path)}: flags without help"


def test_the_walker_sees_a_flag_without_help():
    parser = argparse.ArgumentParser()
    parser.add_argument("--bare")
    parser.add_argument("--fine", help="documented")
    assert _flags_without_help(parser) == ["--bare"]


def test_bench_json_help_names_json_not_figures():
    for path, parser in COMMANDS:
        for action in parser._actions:
            if "--json" in action.option_strings:
                assert "figure" not in (action.help or ""), f"{' '.join(path)} --json: {action.help}"


def test_plot_takes_a_pdf(tmp_path):
    from factorgraph_ai.cli import main

    out = tmp_path / "collision.pdf"
    assert main(["figure", "collision", "--out", str(tmp_path / "results"), "--plot", str(out)]) == 0
    assert out.read_bytes()[:5] == b"%PDF-"
