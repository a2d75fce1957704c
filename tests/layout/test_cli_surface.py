"""The CLI's surface (issue 24): every flag of every subcommand has help, every experiment command
takes the seven shared flags (or names why not, below), and every command that writes figures
takes ``--plot`` as a file of any figure format."""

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


# ---- the seven flags of every experiment command

from factorgraph_ai.sims.experiment_flags import EXPERIMENT_FLAGS  # noqa: E402

#: The experiment commands: these, and every ``fgai panda`` subcommand (a new study is checked
#: without being listed).
EXPERIMENT_COMMANDS = ("fgai table1", "fgai figure collision", "fgai faults", "fgai reproduce")

#: (command, flag) -> why the flag cannot mean anything there. Nothing else may lack one.
EXCEPTIONS = {
    ("fgai table1", "--video"): "Table I streams 400 trials into statistics (no per-tick record is "
    "kept, so there is no run to draw); fgai figure collision --video renders its collision case",
    **{
        ("fgai reproduce", flag): "the whole report: it writes every figure, array and JSON into --out with "
        "the pinned settings and seeds it states, so that report.md matches docs/reproduction.md; each "
        "part's command takes the flag"
        for flag in EXPERIMENT_FLAGS
    },
}


def _experiment_commands():
    for path, parser in COMMANDS:
        name = " ".join(path)
        if name in EXPERIMENT_COMMANDS or (len(path) == 3 and path[1] == "panda"):
            yield name, parser


def _missing_flags(name: str, parser: argparse.ArgumentParser) -> list[str]:
    options = {o for action in parser._actions for o in action.option_strings}
    return [f for f in EXPERIMENT_FLAGS if f not in options and (name, f) not in EXCEPTIONS]


EXPERIMENTS = list(_experiment_commands())


@pytest.mark.parametrize("name,parser", EXPERIMENTS, ids=[n for n, _ in EXPERIMENTS])
def test_every_experiment_takes_the_seven_flags(name, parser):
    assert _missing_flags(name, parser) == [], f"{name}: lacks these shared flags (and no listed exception)"


def test_the_experiment_list_covers_the_commands():
    names = {n for n, _ in EXPERIMENTS}
    assert set(EXPERIMENT_COMMANDS) <= names
    assert {"fgai panda tracking", "fgai panda compare", "fgai panda integral"} <= names
    for command, _flag in EXCEPTIONS:
        assert command in names, f"an exception for {command}, which is not an experiment command"


def test_an_exception_is_only_for_a_flag_the_command_lacks():
    for name, parser in EXPERIMENTS:
        options = {o for action in parser._actions for o in action.option_strings}
        for command, flag in EXCEPTIONS:
            if command == name:
                assert flag not in options, f"{name} takes {flag}: drop its exception"


def test_the_flag_checker_sees_a_missing_flag():
    parser = argparse.ArgumentParser()
    parser.add_argument("--plot", help="x")
    parser.add_argument("--seed", help="x")
    assert _missing_flags("fgai panda new-study", parser) == [
        "--save",
        "--video",
        "--set",
        "--config",
        "--json",
    ]
    assert _missing_flags("fgai reproduce", parser) == []
