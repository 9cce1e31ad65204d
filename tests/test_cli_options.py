"""Options that mean the same on every command (issue 23, "The first hour"; docs/cli.md).

Walks every subcommand's parser and checks the shared options: ``--output-dir`` /
``--force`` on every command that writes files, ``--quiet`` / ``--verbose`` /
``--memory-limit`` everywhere, one ``--seed`` default and range, one ``--guideway``
default, ``--set`` with dotted names (also ``rig simulate``), no bare metavars and no
help text pointing at a document outside the repository.  A few cheap runs check that
``--output-dir`` does what the help says.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest
from _shared import parser_leaves

from hldesign.cli.common import DEFAULT_SEED, OUTPUT_DIR_HELP, parse_assignments
from hldesign.cli.main import build_parser, main
from hldesign.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "rig-logs" / "example_vertical_1.csv"


LEAVES = {p.prog: p for p in parser_leaves(build_parser())}
#: Every command: each writes files (all but ``linear`` and ``rig check`` always or on
#: request; those two with --output-dir).
COMMANDS = ["hldesign simulate", "hldesign study clearance", "hldesign study guideway",
            "hldesign linear",
            "hldesign tune", "hldesign rig scale", "hldesign rig simulate",
            "hldesign rig check", "hldesign rig codegen", "hldesign identify",
            "hldesign sweep"]


def _action(prog: str, option: str):
    found = [a for a in LEAVES[prog]._actions if option in a.option_strings]
    return found[0] if found else None


def test_every_command_is_walked():
    assert sorted(LEAVES) == sorted(COMMANDS)


@pytest.mark.parametrize("prog", COMMANDS)
def test_output_dir_and_force_mean_the_same_everywhere(prog):
    out, force = _action(prog, "--output-dir"), _action(prog, "--force")
    assert out is not None and force is not None, prog
    assert out.metavar == "DIR" and out.nargs is None
    assert out.help.startswith("directory for the"), out.help
    if prog != "hldesign sweep":   # a sweep's store is resumed, not refused
        assert out.help.endswith(OUTPUT_DIR_HELP), out.help
    assert isinstance(force, argparse._StoreTrueAction) and "--output-dir" in force.help


@pytest.mark.parametrize("prog", COMMANDS)
def test_quiet_verbose_memory_limit_everywhere(prog):
    quiet, verbose = _action(prog, "--quiet"), _action(prog, "--verbose")
    assert isinstance(quiet, argparse._StoreTrueAction) and "no progress" in quiet.help
    assert isinstance(verbose, argparse._StoreTrueAction)
    assert _action(prog, "--memory-limit").metavar == "SIZE"


SPEEDS = ["hldesign simulate", "hldesign study clearance", "hldesign linear", "hldesign tune",
          "hldesign sweep"]


@pytest.mark.parametrize("prog", SPEEDS)
def test_speeds_mean_the_same_everywhere(prog, capsys):
    parser = LEAVES[prog]
    positional = ["out"] if prog == "hldesign tune" else []
    assert _action(prog, "--speeds").metavar == "KMH"
    for text in (["1000", "2000"], ["1000,2000"]):
        args = parser.parse_args(positional + ["--speeds", *text])
        assert args.speeds == [1000.0, 2000.0], prog
    for bad in ("1e9", "0", "abc", "1000,1000"):
        with pytest.raises(Exception) as info:   # one-line usage error (exit 2 via main)
            parser.parse_args(positional + ["--speeds", bad])
        assert type(info.value).__name__ == "UsageError", (prog, bad, info.value)


SEEDED = ["hldesign simulate", "hldesign study clearance", "hldesign tune",
          "hldesign rig simulate", "hldesign sweep"]


@pytest.mark.parametrize("prog", SEEDED)
def test_one_seed_default_and_range(prog):
    seed = _action(prog, "--seed")
    assert seed.metavar == "N"
    # sweep: None here, so that a sweep file's seed is not overridden; the default is 1
    assert seed.default in (DEFAULT_SEED, None) and f"default: {DEFAULT_SEED}" in seed.help
    if seed.type is not int:   # tune checks its range with the other numbers (exit 2)
        for bad in ("-1", "1.5", str(2**32)):
            with pytest.raises(argparse.ArgumentTypeError):
                seed.type(bad)
        assert seed.type("0") == 0 and seed.type(str(2**32 - 1)) == 2**32 - 1


def test_the_seed_default_reaches_the_problem_and_the_sweep():
    from hldesign.cli.sweep import definition_from_args
    from hldesign.cli.tune import _problem

    tune = LEAVES["hldesign tune"].parse_args(["out"])
    assert _problem(tune).sample_seed == DEFAULT_SEED
    sweep = build_parser(["sweep"]).parse_args(["sweep", "--speeds", "1000"])
    assert definition_from_args(sweep).seed == DEFAULT_SEED


@pytest.mark.parametrize("prog", [p for p in COMMANDS if p != "hldesign rig scale"])
def test_guideway_default_is_flexible_wherever_it_is_chosen(prog):
    g = _action(prog, "--guideway")
    if g is None:
        return
    assert set(g.choices) == {"flexible", "rigid"}
    # sweep: None = the sweep file's choice, else flexible (SweepDefinition)
    assert g.default in ("flexible", None), (prog, g.default)


def test_sweeps_default_guideway_is_flexible():
    from hldesign.sweep import SweepDefinition

    assert SweepDefinition(speeds_kmh=(1000.0,)).guideway == "flexible"


@pytest.mark.parametrize("prog", COMMANDS)
def test_set_takes_dotted_names(prog):
    s = _action(prog, "--set")
    if s is not None:
        assert s.metavar == "SECTION.KEY=VALUE" and isinstance(s, argparse._AppendAction)


@pytest.mark.parametrize("prog", COMMANDS)
def test_no_bare_metavars(prog):
    """Every option that takes a value shows a metavar or its choices, not ``DEST``."""
    for a in LEAVES[prog]._actions:
        if a.help == argparse.SUPPRESS or a.nargs == 0:
            continue
        assert a.metavar is not None or a.choices is not None, (prog, a.option_strings
                                                                 or a.dest)


def _texts():
    def walk(p):
        yield p
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for c in set(a.choices.values()):
                    yield from walk(c)

    for p in walk(build_parser()):
        yield p.prog, p.description or ""
        for a in p._actions:
            if a.help and a.help != argparse.SUPPRESS:
                yield p.prog, a.help


def test_no_help_text_points_outside_the_repository():
    for prog, text in _texts():
        # the project's private names of its sources, a sibling folder, an absolute path
        assert not re.search(r"seed 0\d\d|shared/|\.\./|(?<![\w.])/(?:work|home|root)/",
                             text), (prog, text)
        for doc in re.findall(r"docs/[\w.-]+\.md", text):
            assert (ROOT / doc).exists(), (prog, doc)


def test_a_name_given_twice_to_set_is_refused():
    with pytest.raises(ParameterError, match="guideway.span_count given twice"):
        parse_assignments(["guideway.span_count=3", "guideway.span_count=4"])
    assert parse_assignments(["a.b=1", "a.c=2"]) == {"a.b": 1.0, "a.c": 2.0}


def test_rig_simulate_set_takes_the_dotted_names_and_the_rig_names():
    from hldesign.cli.rig import rig_overrides

    assert rig_overrides(["secondary.vertical_damping=200", "rig.loadcell_gain=1.1"],
                         "vertical") == ({"secondary.vertical_damping": 200.0},
                                         {"loadcell_gain": 1.1})
    assert rig_overrides(["c_secondary=200"], "vertical") == ({}, {"c_secondary": 200.0})
    assert rig_overrides(["secondary.lateral_stiffness=900"], "lateral") == (
        {"secondary.lateral_stiffness": 900.0}, {})
    with pytest.raises(ParameterError, match="this is a vertical run"):
        rig_overrides(["secondary.lateral_damping=20"], "vertical")
    with pytest.raises(ParameterError, match="already given as --set c_secondary"):
        rig_overrides(["c_secondary=1", "secondary.vertical_damping=2"], "vertical")


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


@pytest.mark.parametrize("argv", [
    ["simulate", "--speeds", "1000", "--out", "r.npz", "--output-dir", "d"],
    ["rig", "scale", "--out", "s.toml", "--output-dir", "d"],
    ["rig", "simulate", "--out", "r.csv", "--output-dir", "d"],
    ["rig", "check", str(LOG), "--json", "c.json", "--output-dir", "d"],
    ["sweep", "--speeds", "1000", "--store", "s.zarr", "--output-dir", "d", "--quiet"],
])
def test_a_file_option_and_output_dir_together_are_refused(tmp_path, monkeypatch, capsys,
                                                           argv):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    _one_line_error(capsys, "not both")
    assert not (tmp_path / "d").exists()


def test_output_dir_of_the_rig_commands(tmp_path, capsys):
    d = tmp_path / "rig"
    assert main(["rig", "simulate", "--duration", "1", "--output-dir", str(d), "--quiet",
                 "--set", "secondary.vertical_damping=150"]) == 0
    log = d / f"rig_vertical_seed{DEFAULT_SEED}.csv"
    assert "c_secondary" in log.read_text() and "150" in log.read_text()
    assert main(["rig", "check", str(log), "--output-dir", str(tmp_path / "chk")]) == 0
    assert (tmp_path / "chk" / "check.json").exists()
    assert main(["rig", "scale", "--output-dir", str(tmp_path / "sc")]) == 0
    assert [p.name for p in (tmp_path / "sc").iterdir()] == ["krri2021_full_scaled.toml"]
    capsys.readouterr()
    # a second run into the same, now non-empty, directory is refused without --force
    assert main(["rig", "scale", "--output-dir", str(tmp_path / "sc")]) == 2
    _one_line_error(capsys, "not empty")
    assert main(["rig", "scale", "--output-dir", str(tmp_path / "sc"), "--force"]) == 0


def test_simulate_output_dir_writes_one_result_per_speed(tmp_path, capsys):
    from hldesign.simulation import SimulationResult

    d = tmp_path / "sim"
    rc = main(["simulate", "--speeds", "1000", "2000", "--set", "guideway.span_count=3",
               "--output-dir", str(d), "--no-fail-on-contact"])
    assert rc == 0, capsys.readouterr().err
    assert sorted(p.name for p in d.iterdir()) == ["result_1000kmh.npz", "result_2000kmh.npz"]
    assert SimulationResult.load(d / "result_2000kmh.npz").metadata["speed_m_s"] == \
        pytest.approx(2000 / 3.6)


def test_sweep_output_dir_is_the_store_inside_it_and_resumes(tmp_path, capsys):
    argv = ["sweep", "--speeds", "1000", "--tracks", "none", "--realisations", "1",
            "--workers", "1", "--set", "guideway.span_count=3", "--output-dir",
            str(tmp_path / "sw")]
    assert main(argv + ["--quiet"]) == 0
    assert (tmp_path / "sw" / "sweep.zarr").is_dir()
    capsys.readouterr()
    assert main(argv) == 0   # the same sweep again: resumed, nothing run
    assert "0 crossings run, 1 already in" in capsys.readouterr().err


def test_identify_output_dir_holds_the_json_and_the_plots(tmp_path, capsys):
    d = tmp_path / "id"
    rc = main(["identify", str(LOG), "--no-split-half", "--output-dir", str(d)])
    assert rc in (0, 1), capsys.readouterr().err
    assert sorted(p.name for p in d.iterdir()) == ["example_vertical_1_fit.png",
                                                    "identify.json"]
