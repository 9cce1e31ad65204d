"""Property-based tests of the command line and the parameter reader (hypothesis).

Every generated input is invalid by construction; the property is the CLI's contract
for bad input: exit code 2, exactly one line on stderr naming the problem, no
traceback, and bounded time (hypothesis deadline) and memory (the process's peak
resident size grows by less than 300 MiB over the whole module).  The examples are
few and the models small so that the module stays a few seconds.
"""

from __future__ import annotations

import contextlib
import io
import math
import resource

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hldesign.cli.common import MAX_MODES_PER_SPAN, SPEED_RANGE_KMH
from hldesign.cli.main import main
from hldesign.errors import ParameterError
from hldesign.parameters import load_parameter_set

FUZZ = settings(max_examples=25, deadline=10_000, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

_RSS0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux


def run_cli(argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except SystemExit as exc:  # --help and --version only
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def assert_refused(rc, err, argv):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (argv, rc, err)
    assert "Traceback" not in err, (argv, err)
    assert len(lines) == 1 and "error:" in lines[0], (argv, err)
    assert "np.float64" not in err and "internal error" not in err, (argv, err)


# --------------------------------------------------------------------------
# bad values of the numeric options
# --------------------------------------------------------------------------
junk_text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), min_size=1,
                    max_size=12).filter(lambda s: not s.startswith("-"))
huge_or_odd = st.sampled_from(["nan", "inf", "-inf", "1e300", "-1e300", "1e-300", "0", "-0",
                               "1e309", "0x10", "1_000", "  ", "∞"])


def _bad_number(ok):
    """A number (as text) that is outside the valid range ``ok(x)``, or junk text."""
    def bad(text):
        try:
            x = float(text)
        except ValueError:
            return True
        return not ok(x)
    return st.one_of(huge_or_odd, junk_text,
                     st.floats(allow_nan=True, allow_infinity=True).map(repr)).filter(bad)


lo, hi = SPEED_RANGE_KMH
bad_speed = _bad_number(lambda x: lo <= x <= hi)
bad_modes = _bad_number(lambda x: x == int(x) and 1 <= x <= MAX_MODES_PER_SPAN
                        if math.isfinite(x) else False)
bad_seed = _bad_number(lambda x: math.isfinite(x) and x == int(x) and 0 <= x < 2**32)
bad_dt = _bad_number(lambda x: 1e-7 <= x <= 0.1)


def _not_a_size(text):
    from hldesign.resources import parse_bytes

    try:
        parse_bytes(text)
    except ParameterError:
        return True
    return False


bad_size = st.one_of(st.sampled_from(["0", "-1G", "12Q", "nan", "1e30", "G", ""]),
                     junk_text).filter(_not_a_size)


@FUZZ
@given(command=st.sampled_from([["simulate"], ["study", "clearance"], ["linear"]]),
       value=bad_speed)
def test_bad_speeds_are_refused(tmp_path, command, value):
    argv = [*command, "--speeds", value, "--output-dir" if command[0] != "simulate" else "--seed",
            str(tmp_path / "o") if command[0] != "simulate" else "1"]
    assert_refused(*run_cli(argv)[::2], argv)


@FUZZ
@given(command=st.sampled_from([["simulate", "--speeds", "1000"], ["study", "clearance"],
                                ["linear"]]),
       option=st.sampled_from(["--modes", "--seed", "--dt", "--memory-limit"]),
       data=st.data())
def test_bad_numeric_options_are_refused(command, option, data):
    if command[0] == "linear" and option in ("--seed", "--dt"):
        option = "--modes"
    strategy = {"--modes": bad_modes, "--seed": bad_seed, "--dt": bad_dt,
                "--memory-limit": bad_size}[option]
    value = data.draw(strategy)
    argv = [*command, f"{option}={value}"]
    assert_refused(*run_cli(argv)[::2], argv)


#: Fields and a strategy of values outside their physical range.
_FIELDS = ["vehicle.carbody_mass", "vehicle.frame_mass", "primary.vertical_stiffness",
           "primary.lateral_damping", "secondary.vertical_stiffness", "guideway.youngs_modulus",
           "guideway.span_count", "guideway.damping_ratio", "magnets.lateral_clearance",
           "environment.gravity"]
bad_magnitude = st.one_of(
    st.floats(min_value=1e14, max_value=1e308).map(repr),
    st.floats(min_value=-1e308, max_value=-1e-300).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e300", "abc", "", "1e-300"]))


@FUZZ
@given(command=st.sampled_from([["simulate", "--speeds", "1000"], ["study", "clearance"],
                                ["linear"]]),
       field=st.sampled_from(_FIELDS), value=bad_magnitude)
def test_absurd_parameter_overrides_are_refused(command, field, value):
    argv = [*command, "--set", f"{field}={value}"]
    assert_refused(*run_cli(argv)[::2], argv)


# --------------------------------------------------------------------------
# the parameter reader: any text gives a ParameterSet or a ParameterError
# --------------------------------------------------------------------------
GOOD = load_parameter_set("kisilowski2020").to_toml()


@FUZZ
@given(data=st.data())
def test_parameter_reader_never_raises_anything_else(tmp_path, data):
    kind = data.draw(st.sampled_from(["truncate", "replace", "insert", "bytes", "bom"]))
    text = GOOD.encode("utf-8")
    if kind == "truncate":
        text = text[: data.draw(st.integers(0, len(text)))]
    elif kind == "replace":
        i = data.draw(st.integers(0, len(text) - 1))
        text = text[:i] + data.draw(st.binary(min_size=1, max_size=8)) + text[i + 1:]
    elif kind == "insert":
        i = data.draw(st.integers(0, len(text)))
        text = text[:i] + data.draw(junk_text).encode("utf-8") + text[i:]
    elif kind == "bytes":
        text = data.draw(st.binary(max_size=200))
    else:
        text = b"\xef\xbb\xbf" + text
    path = tmp_path / "fuzz.toml"
    path.write_bytes(text)
    try:
        ps = load_parameter_set(path)
    except ParameterError as exc:
        msg = str(exc)
        assert str(path) in msg, msg
        assert "np.float64" not in msg
        return
    assume(ps is not None)
    # a file that loads is a valid set: every value finite and in range
    assert all(math.isfinite(v) for v in ps.flat().values())


@FUZZ
@given(field=st.sampled_from(_FIELDS), value=bad_magnitude)
def test_bad_values_in_a_parameter_file_give_one_line_via_the_cli(tmp_path, field, value):
    section, key = field.split(".")
    lines, current = [], None
    for line in GOOD.splitlines():
        if line.startswith("["):
            current = line.strip("[]")
        if current == section and line.split("=")[0].strip() == key:
            v = value if value not in ("", "abc") else f'"{value}"'
            line = f"{key} = {v}"
        lines.append(line)
    path = tmp_path / "p.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    argv = ["linear", "--parameters", str(path)]
    rc, _, err = run_cli(argv)
    assert_refused(rc, err, argv)
    assert str(path) in err


def test_memory_stayed_bounded():
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - _RSS0) / 1024
    assert grown_mib < 300, f"peak RSS grew by {grown_mib:.0f} MiB during the fuzz tests"


@pytest.mark.parametrize("argv", [["--help"], ["study", "--help"], ["linear", "--help"],
                                  ["simulate", "--help"], ["--version"]])
def test_help_and_version_exit_0(argv):
    rc, out, err = run_cli(argv)
    assert rc == 0 and out and not err
