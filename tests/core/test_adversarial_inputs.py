"""Adversarial inputs: every file any command reads, every numeric setting.

Two rules are under test, each applied everywhere:

* one reader for every input file (:mod:`sea_fmu.core.inputfile`): a FIFO, a link to
  ``/dev/zero``, a folder or a 2 GB sparse file is refused without blocking or
  reading, and a structured file (JSON, YAML) nested 100 000 deep or holding an
  integer of 5000 digits is refused by name, never a traceback;
* one typed, bounded check for every numeric setting (:func:`sea_fmu.core.params.check_value`,
  ``check_integer``, ``check_typed``): a boolean where a number is expected, a string
  in a typed file, a non-integral Integer, a huge integer, NaN and infinities, an
  out-of-range value, whether it comes from a parameter file, the command line or
  a scenario.

Every CLI case runs ``python -m sea_fmu.cli`` in a fresh interpreter and asserts exit
2, the culprit (file, option or field) named in the message and no "Traceback".
The subprocess ``timeout`` is only a guard against a hang (the defect under test:
a FIFO read blocks forever): the commands refuse before any work, in about a second
idle; 300 s leaves room for a machine loaded many times over.
"""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sea_fmu.core import inputfile
from sea_fmu.core.errors import ParameterError
from sea_fmu.core.inputfile import InputFileError, check_tree, load_json, read_regular_file
from sea_fmu.core.params import (
    INT32_MAX,
    ParameterFileError,
    check_integer,
    check_typed,
    check_value,
    load_param_file,
)

pytestmark = pytest.mark.slow

#: A guard against a hang only (see the module docstring), never against slowness.
HANG_GUARD_S = 300
DEEP = 100_000            # levels of '[' (Python's json recursion limit is ~1000)
HUGE_DIGITS = 5000        # above Python's int-string limit of 4300 digits
BIG = "1" + "0" * 350     # an integer a float cannot hold (1e350), within MAX_INT_DIGITS


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *args], capture_output=True,
                          text=True, timeout=HANG_GUARD_S)


def assert_refused(r: subprocess.CompletedProcess, *culprits: str) -> None:
    """Exit 2, every culprit named on stderr, no traceback."""
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    for culprit in culprits:
        assert culprit in r.stderr, (culprit, r.stderr[-3000:])


# ----------------------------------------------------------------------------- files
def params_doc(value_text: str = "0.0007", key: str = "J_A") -> str:
    """A parameter file whose ``parameters.<key>`` is the JSON text ``value_text``."""
    head = '{"format": "sea-fmu-params", "version": 1, "parameters": '
    return head + "{" + f'"{key}": {value_text}' + "}}"


def special_file(tmp_path: Path, kind: str, suffix: str = ".input") -> Path:
    """A file of the given hostile kind, named after it."""
    path = tmp_path / f"{kind}{suffix}"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev-zero":
        path.symlink_to("/dev/zero")
    elif kind == "folder":
        path.mkdir()
    elif kind == "sparse-2GB":
        path.touch()
        os.truncate(path, 2 << 30)  # no block written: refused by its size, never read
    else:
        raise ValueError(kind)
    return path


SPECIAL = ["fifo", "dev-zero", "folder", "sparse-2GB"]
#: What the reader says for each kind.
SPECIAL_WORDS = {"fifo": "not a regular file", "dev-zero": "not a regular file",
                 "folder": "not a regular file", "sparse-2GB": "larger than"}

#: Parameter files that parse but must not be read as numbers: (id, text, words).
BAD_PARAM_FILES = [
    ("deep-nesting", params_doc("[" * DEEP), "nested deeper than MAX_DEPTH"),
    ("huge-integer", params_doc("7" * HUGE_DIGITS), "integer of 5000 digits"),
    ("integer-beyond-float", params_doc(BIG), "parameters.J_A: must be finite"),
    ("boolean", params_doc("true"), "parameters.J_A: expected a number, got True"),
    ("string", params_doc('"0.0007"'), "parameters.J_A: expected a number"),
    ("NaN", params_doc("NaN"), "NaN is not a number"),
    ("Infinity", params_doc("-Infinity"), "Infinity is not a number"),
    ("1e999", params_doc("1e999"), "parameters.J_A: must be finite"),
    ("out-of-range", params_doc("0.2", "T_d"), "parameters.T_d: must be <= 0.05"),
    ("many-nodes", params_doc("0.0007").replace(
        '"parameters"', '"source": {' + ", ".join(f'"k{i}": [0]' for i in range(60_000))
        + '}, "parameters"'), "more than MAX_NODES"),
]


@pytest.mark.parametrize("kind", SPECIAL)
def test_design_refuses_a_special_params_file(tmp_path, kind):
    path = special_file(tmp_path, kind)
    assert_refused(cli("design", "--params", str(path)), str(path), SPECIAL_WORDS[kind])


@pytest.mark.parametrize("case, text, words", BAD_PARAM_FILES, ids=[c[0] for c in BAD_PARAM_FILES])
def test_design_refuses_a_bad_params_file(tmp_path, case, text, words):
    path = tmp_path / f"{case}.json"
    path.write_text(text)
    assert_refused(cli("design", "--params", str(path)), str(path), words)


@pytest.mark.parametrize("command", [["rig", "--fast", "--wait", "1"],
                                     ["build", "--native", "--out", "{out}", "SeaController"]],
                         ids=["rig", "build-native"])
@pytest.mark.parametrize("kind", ["fifo", "sparse-2GB", "huge-integer", "boolean"])
def test_rig_and_build_refuse_bad_params_files(tmp_path, command, kind):
    if kind in SPECIAL:
        path, words = special_file(tmp_path, kind), SPECIAL_WORDS[kind]
    else:
        _, text, words = next(c for c in BAD_PARAM_FILES if c[0] == kind)
        path = tmp_path / f"{kind}.json"
        path.write_text(text)
    out = tmp_path / "out"
    args = [a.replace("{out}", str(out)) for a in command]
    assert_refused(cli(*args, "--params", str(path)), str(path), words)
    assert not out.exists()  # nothing built from a refused file


# ----------------------------------------------------------------------------- scenarios
MINI = """\
name: mini
time: {start: 0.0, stop: 0.01, step: 0.001}
instances:
  controller:
    fmu: SeaController
    parameters: {mode: 0, Ts: 0.001}
  plant:
    fmu: SeaPlant
    parameters: {load_mode: 0}
connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}
sources:
  controller.tau_ref: {kind: sine, amplitude: 0.01, frequency: 2.0}
"""


def scenario(**replace: str) -> str:
    """MINI with the text after ``key:`` on the line of each key of ``replace`` replaced."""
    lines = MINI.splitlines()
    for key, new in replace.items():
        i = next(i for i, line in enumerate(lines) if line.strip().startswith(f"{key}:"))
        indent = lines[i][:len(lines[i]) - len(lines[i].lstrip())]
        lines[i] = f"{indent}{key}: {new}"
    return "\n".join(lines) + "\n"


def plant_parameters(text: str) -> str:
    """MINI with the plant's ``parameters:`` mapping replaced by ``text``."""
    return MINI.replace("    parameters: {load_mode: 0}\n", f"    parameters: {text}\n")


#: (id, scenario text, words in the message).
#: Parameter values are checked against the FMU variable's type and range, the fields
#: by the schema: the same rule and message shape as the parameter files and options.
BAD_SCENARIOS = [
    ("yaml-deep", MINI + "x: " + "[" * DEEP + "\n", "nesting depth"),  # libyaml's own limit
    ("yaml-huge-integer", MINI + "x: " + "7" * HUGE_DIGITS + "\n", "cannot be read"),
    ("param-huge-integer", plant_parameters(f"{{load_mode: 0, K_s: {'9' * HUGE_DIGITS}}}"),
     "cannot be read"),
    ("param-beyond-float", plant_parameters(f"{{load_mode: 0, K_s: {BIG}}}"),
     "plant.K_s is Real: must be finite"),
    ("param-bool-for-real", plant_parameters("{load_mode: 0, K_s: true}"),
     "plant.K_s is Real: expected a number, got True"),
    ("param-string-for-real", plant_parameters("{load_mode: 0, K_s: '0.05'}"),
     "plant.K_s is Real: expected a number, got '0.05'"),
    ("param-nan", plant_parameters("{load_mode: 0, K_s: .nan}"),
     "parameters.K_s: must be finite"),
    ("param-inf", plant_parameters("{load_mode: 0, K_s: -.inf}"),
     "parameters.K_s: must be finite"),
    ("param-non-integral-integer", plant_parameters("{load_mode: 0.5}"),
     "plant.load_mode is Integer: expected an integer, got 0.5"),
    ("param-bool-for-integer", plant_parameters("{load_mode: true}"),
     "plant.load_mode is Integer: expected an integer, got True"),
    ("param-integer-out-of-int32", plant_parameters("{load_mode: 0, seed: 1099511627776}"),
     f"plant.seed is Integer: must be <= {INT32_MAX}"),
    ("param-out-of-range", plant_parameters("{load_mode: 0, T_d: 0.2}"), "T_d: must be <="),
    ("field-bool-for-number", scenario(time="{start: 0.0, stop: true, step: 0.001}"),
     "time.stop: input should be a valid number (got True)"),
    ("field-string-for-number", scenario(time="{start: 0.0, stop: '0.01', step: 0.001}"),
     "time.stop: input should be a valid number (got '0.01')"),
    ("field-beyond-float", scenario(time=f"{{start: 0.0, stop: {BIG}, step: 0.001}}"),
     "time.stop: input should be a valid number (got an integer of 351 digits)"),
    ("field-nan", scenario(time="{start: 0.0, stop: .nan, step: 0.001}"), "time.stop"),
    ("source-bool", scenario(**{"controller.tau_ref": "{kind: sine, amplitude: true, "
                                                      "frequency: 2.0}"}),
     "amplitude: input should be a valid number (got True)"),
    ("source-seed-out-of-int32", scenario(**{"controller.tau_ref": "{kind: noise, std: 0.01, "
                                                                   "seed: 1099511627776}"}),
     "seed: input should be less than or equal to 2147483647"),
    ("variant-bool-for-real", MINI + "variants:\n  a: {plant.K_s: true}\n",
     "plant.K_s is Real: expected a number, got True"),
    ("grid-value-bool-for-real",
     MINI + "grid:\n  - {param: plant.K_s, values: [0.04, false]}\n",
     "grid[0].values[1]: plant.K_s is Real: expected a number, got False"),
]


#: What the FMU check (limits.check_fmu_file) says of each special file given as an FMU.
FMU_WORDS = {"fifo": " is neither a regular file nor a folder",
             "dev-zero": " is neither a regular file nor a folder",
             "folder": " has no modelDescription.xml",
             "sparse-2GB": " is 2147483648 bytes; an FMU is limited to MAX_FMU_BYTES"}


def _scenario_files(folder: Path) -> dict[str, tuple[Path, str]]:
    """Every bad scenario of :data:`BAD_SCENARIOS` and of the special files, by case id."""
    files: dict[str, tuple[Path, str]] = {}
    for case, text, words in BAD_SCENARIOS:
        path = folder / f"{case}.yaml"
        path.write_text(text)
        files[case] = (path, words)
    for kind in SPECIAL:  # the scenario file itself, a params: file, a table file
        special = special_file(folder, kind)
        files[f"scenario-{kind}"] = (special, SPECIAL_WORDS[kind])
        path = folder / f"params-{kind}.yaml"
        path.write_text(plant_parameters("{load_mode: 0}").replace(
            "    fmu: SeaPlant\n", f"    fmu: SeaPlant\n    params: {special}\n"))
        files[f"params-{kind}"] = (path, f"instances.plant.params: {special}")
        path = folder / f"table-{kind}.yaml"
        path.write_text(scenario(**{"controller.tau_ref": f"{{kind: table, file: {special}}}"}))
        files[f"table-{kind}"] = (path, f"file: cannot read {special}")
        fmu = special_file(folder, kind, ".fmu")  # an instance's FMU archive
        path = folder / f"fmu-{kind}.yaml"
        path.write_text(MINI.replace("fmu: SeaPlant\n", f"fmu: {fmu}\n"))
        files[f"fmu-{kind}"] = (path, f"{fmu}" + FMU_WORDS[kind])
    for case, text, words in BAD_PARAM_FILES:  # a scenario instance's params: file
        pfile = folder / f"{case}.json"
        pfile.write_text(text)
        path = folder / f"params-{case}.yaml"
        path.write_text(MINI.replace("    fmu: SeaPlant\n",
                                     f"    fmu: SeaPlant\n    params: {pfile}\n"))
        files[f"params-{case}"] = (path, f"{pfile}:")
    return files


@pytest.fixture(scope="module")
def validated(tmp_path_factory):
    """One ``sea-fmu validate`` of every bad scenario (a process each would cost minutes)."""
    folder = tmp_path_factory.mktemp("bad-scenarios")
    files = _scenario_files(folder)
    r = cli("validate", *(str(p) for p, _ in files.values()))
    return files, r


SCENARIO_CASES = ([c[0] for c in BAD_SCENARIOS]
                  + [f"{where}-{kind}" for where in ("scenario", "params", "table", "fmu")
                     for kind in SPECIAL]
                  + [f"params-{c[0]}" for c in BAD_PARAM_FILES])


def test_validate_refuses_every_bad_scenario_at_once(validated):
    files, r = validated
    assert_refused(r)
    named = {str(p) for p, _ in files.values() if str(p) in r.stderr}
    assert named == {str(p) for p, _ in files.values()}


@pytest.mark.parametrize("case", SCENARIO_CASES)
def test_validate_names_the_culprit(validated, case):
    files, r = validated
    path, words = files[case]
    lines = [line for line in r.stderr.splitlines() if line.startswith(f"{path}")
             or f" {path}" in line]
    assert any(words in line for line in lines), (case, words, lines or r.stderr[-3000:])


@pytest.mark.parametrize("command", ["run", "export-ssp"])
@pytest.mark.parametrize("case", ["scenario-fifo", "params-deep-nesting",
                                  "param-bool-for-real"])
def test_run_and_export_refuse_bad_scenarios(tmp_path, command, case):
    files = _scenario_files(tmp_path)
    path, words = files[case]
    out = tmp_path / "out"
    args = ["--out", str(out), "--no-plots"] if command == "run" else ["-o", str(out)]
    r = cli(command, str(path), *args)
    assert_refused(r, words)
    assert not out.exists()


# ----------------------------------------------------------------------------- options
OPTION_CASES = [
    ("design-set-bool", ["design", "--set", "J_A=true"], "J_A: expected a number, got 'true'"),
    ("design-set-nan", ["design", "--set", "K_s=nan"], "K_s: must be finite"),
    ("design-set-inf", ["design", "--set", "rho=-inf"], "rho: must be finite"),
    ("design-set-huge", ["design", "--set", "rho=" + "9" * HUGE_DIGITS], "rho: must be finite"),
    ("design-set-non-integral", ["design", "--set", "pade_order=2.5"], "pade_order"),
    ("design-set-out-of-range", ["design", "--set", "T_d=1"], "T_d: must be <= 0.05"),
    ("build-set-bool", ["build", "--native", "--out", "{out}", "SeaController", "--set",
                        "J_A=true"], "J_A: expected a number, got 'true'"),
    ("build-set-non-integral", ["build", "--native", "--out", "{out}", "SeaController",
                                "--set", "pade_order=2.5"],
     "pade_order: expected an integer, got '2.5'"),
    ("build-set-huge", ["build", "--native", "--out", "{out}", "SeaController", "--set",
                        "rho=" + BIG], "rho: must be finite"),
    ("rig-set-bool-for-integer", ["rig", "--fast", "--wait", "1", "--set", "load_mode=true"],
     "load_mode: expected an integer, got 'true'"),
    ("rig-set-huge-seed", ["rig", "--fast", "--wait", "1", "--set", "seed=1e30"],
     f"seed: must be <= {INT32_MAX}, got '1e30'"),
    ("rig-set-seed-5000-digits", ["rig", "--fast", "--wait", "1", "--set",
                                  "seed=" + "9" * HUGE_DIGITS], f"seed: must be <= {INT32_MAX}"),
    ("rig-seed-beyond-int32", ["rig", "--fast", "--wait", "1", "--seed", "4294967296"],
     f"seed: must be <= {INT32_MAX}"),
    ("rig-delay-nan", ["rig", "--fast", "--wait", "1", "--delay", "nan"], "T_d: must be finite"),
    ("rig-delay-out-of-range", ["rig", "--fast", "--wait", "1", "--delay", "0.2"],
     "T_d: must be <= 0.05"),
    ("rig-reply-delay-inf", ["rig", "--fast", "--wait", "1", "--reply-delay", "inf"],
     "reply_delay: must be finite"),
    ("rig-reply-delay-every-negative", ["rig", "--fast", "--wait", "1",
                                        "--reply-delay-every", "-1"],
     "reply_delay_every: must be >= 0"),
    ("rig-port-out-of-range", ["rig", "--fast", "--wait", "1", "--port", "70000"], "port"),
    ("rig-timeout-nan", ["rig", "--fast", "--wait", "1", "--timeout", "nan"], "timeout"),
    ("run-stop-time-nan", ["run", "{scenario}", "--no-plots", "--out", "{out}",
                           "--stop-time", "nan"], "--stop-time nan: must be finite"),
    ("run-stop-time-huge", ["run", "{scenario}", "--no-plots", "--out", "{out}",
                            "--stop-time", "9" * HUGE_DIGITS], "--stop-time"),
    ("sweep-workers-huge", ["sweep", str(Path(__file__).parents[2] / "scenarios"
                                      / "robustness.yaml"), "--out", "{out}", "--workers",
                            "99999999999"], "workers: must be <= 256"),
    ("run-overrun-budget-huge", ["run", "{scenario}", "--no-plots", "--out", "{out}",
                                 "--overrun-budget", "9" * 30],
     "--overrun-budget: must be <= "),
]


@pytest.mark.parametrize("case, args, words", OPTION_CASES, ids=[c[0] for c in OPTION_CASES])
def test_options_are_checked(tmp_path, case, args, words):
    path = tmp_path / "mini.yaml"
    path.write_text(MINI)
    out = tmp_path / "out"
    args = [a.replace("{out}", str(out)).replace("{scenario}", str(path)) for a in args]
    assert_refused(cli(*args), words)
    assert not out.exists()


# ----------------------------------------------------------------------------- the rules
def _no_open(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError(f"os.open{args} called: the reader opened a file it must refuse")

    monkeypatch.setattr(inputfile.os, "open", refuse)


@pytest.mark.parametrize("kind", SPECIAL)
def test_the_reader_refuses_before_opening(tmp_path, monkeypatch, kind):
    """A FIFO is never opened (no wait for a writer), a 2 GB file never read."""
    path = special_file(tmp_path, kind)
    _no_open(monkeypatch)
    with pytest.raises(OSError) as info:
        read_regular_file(path, 1 << 20)
    assert info.value.errno == (errno.EFBIG if kind == "sparse-2GB" else errno.EINVAL)
    assert info.value.filename == str(path)


def test_the_reader_reads_at_most_the_limit(tmp_path):
    path = tmp_path / "f.txt"
    path.write_bytes(b"x" * 100)
    assert read_regular_file(path, 100) == b"x" * 100
    with pytest.raises(OSError) as info:
        read_regular_file(path, 99)
    assert info.value.errno == errno.EFBIG


@pytest.mark.parametrize("text, words, line", [
    ("{\n\n" + '"a": ' + "[" * DEEP, "nested deeper than MAX_DEPTH = 50", 3),
    ("[" * 51 + "]" * 51, "nested deeper than MAX_DEPTH = 50", 1),
    ("{\n" + '"a": ' + "1" * 401 + "}", "an integer of 401 digits", 2),
    ("{\n" + '"a": ' + "1" * 6000 + "}", "an integer of 6000 digits", 2),
    ('{"a": NaN}', "NaN is not a number", None),
    ('{"a": 1,\n "b": }', "is not JSON", 2),
    ("[" + ",".join(["0"] * 100_000) + "]", "more than MAX_NODES = 100000", None),
])
def test_json_is_bounded_and_names_the_line(text, words, line):
    with pytest.raises(InputFileError, match=words) as info:
        load_json(text, "f.json")
    assert info.value.line == line
    assert str(info.value).startswith("f.json" + (f":{line}: " if line else ": "))


def test_json_within_the_bounds_is_read():
    text = "[" * 49 + "1" * 400 + "]" * 49  # 50 levels with the number
    data = load_json(text, "f.json")
    for _ in range(48):
        data = data[0]
    assert data == [int("1" * 400)]


def test_the_tree_walk_counts_shared_nodes_once_per_parent():
    leaf: list = []
    level = [leaf, leaf]
    for _ in range(30):  # 2**31 nodes expanded, 31 objects
        level = [level, level]
    with pytest.raises(inputfile.TreeLimitError) as info:
        check_tree(level, lambda n: n if isinstance(n, list) else ())
    assert info.value.kind == "nodes"
    loop: list = []
    loop.append(loop)
    with pytest.raises(inputfile.TreeLimitError) as info:
        check_tree(loop, lambda n: n)
    assert info.value.kind == "cycle"
    assert check_tree([[1, 2], [3]], lambda n: n if isinstance(n, list) else ()) == (6, 3)


def test_a_params_file_error_names_file_line_and_key(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"format": "sea-fmu-params", "version": 1,\n"parameters": {"J_A": '
                    + "[" * DEEP)
    with pytest.raises(ParameterFileError) as info:
        load_param_file(path)
    assert str(info.value).startswith(f"{path}:2: nested deeper than MAX_DEPTH")
    assert isinstance(info.value, InputFileError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("value, words", [
    (True, "expected a number, got True"),
    (False, "expected a number, got False"),
    (None, "expected a number, got None"),
    ([1.0], "expected a number, got [1.0]"),
    (10 ** 400, "must be finite, got an integer of 401 digits"),
    (float("nan"), "must be finite, got nan"),
    (float("-inf"), "must be finite, got -inf"),
    ("nan", "must be finite, got 'nan'"),
    ("1e999", "must be finite, got '1e999'"),
    ("heavy", "expected a number, got 'heavy'"),
    (-1.0, "must be > 0, got -1"),
])
def test_check_value_one_rule(value, words):
    with pytest.raises(ParameterError, match="^" + re.escape(f"K_s: {words}")):
        check_value("K_s", value)


def test_check_value_text_only_where_allowed():
    assert check_value("K_s", " 0.05 ") == 0.05  # command-line text
    with pytest.raises(ParameterError, match="expected a number, got '0.05'"):
        check_value("K_s", "0.05", text=False)  # a typed file's string


@pytest.mark.parametrize("value, expected", [(2, 2), (2.0, 2), ("3", 3), ("3.0", 3),
                                             (-5, -5)])
def test_check_integer_accepts_whole_numbers(value, expected):
    got = check_integer("n", value)
    assert got == expected and type(got) is int


@pytest.mark.parametrize("value, words", [
    (2.5, "expected an integer, got 2.5"), (True, "expected an integer, got True"),
    ("two", "expected an integer, got 'two'"), (float("nan"), "must be finite"),
    (2 ** 31, f"must be <= {INT32_MAX}"), (-(2 ** 31) - 1, "must be >= -2147483648"),
    (10 ** 5000, "got an integer of 5001 digits"),
    ("9" * HUGE_DIGITS, f"must be <= {INT32_MAX}, got '999"),  # text Python cannot convert
    ("-" + "9" * HUGE_DIGITS, "must be >= -2147483648, got '-999"),
], ids=["2.5", "True", "two", "nan", "2**31", "-2**31-1", "10**5000", "text-5000-digits",
        "text-minus-5000-digits"])
def test_check_integer_refuses(value, words):
    with pytest.raises(ParameterError, match=words):
        check_integer("n", value)


@pytest.mark.parametrize("value, type_, bounds, words", [
    (True, "Real", {}, "expected a number"),
    (1, "Boolean", {}, "expected true or false, got 1"),
    (1.5, "String", {}, "expected a string"),
    (11.0, "Real", {"maximum": "10"}, "must be <= 10"),
    (-1, "Integer", {"minimum": "0"}, "must be >= 0"),
    (3, "Enumeration", {"maximum": "2"}, "must be <= 2"),
    (1.0, "Clock", {}, "cannot be set"),
])
def test_check_typed_against_declared_type_and_range(value, type_, bounds, words):
    with pytest.raises(ParameterError, match=f"^inst.var: {words}"):
        check_typed("inst.var", value, type_, **bounds)


def test_check_typed_parses_text_only_when_told():
    assert check_typed("v", "true", "Boolean", text=True) is True
    assert check_typed("v", "4", "Integer", text=True) == 4
    with pytest.raises(ParameterError):
        check_typed("v", "4", "Integer")


def test_params_file_json_round_trip_is_accepted(tmp_path):
    """The readers refuse what they must and nothing else: identify's own output shape."""
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"format": "sea-fmu-params", "version": 1,
                                "parameters": {"J_A": 7e-4, "T_d": 0.0015, "K_s": 1},
                                "intervals": {"J_A": [6e-4, 8e-4]}, "source": {"n": 3}}))
    assert load_param_file(path) == {"J_A": 7e-4, "T_d": 0.0015, "K_s": 1.0}


def test_an_input_file_error_inside_a_run_is_exit_2():
    """A file read on the way (not by the scenario checks) is bad input, not a failed run."""
    import typer

    from sea_fmu.cli.errors import run_errors

    with pytest.raises(typer.Exit) as info, run_errors("x.yaml", "result"):
        raise InputFileError("p.json", "cannot be read: not a regular file", None)
    assert info.value.exit_code == 2


@pytest.mark.parametrize("kind", ["fifo", "sparse-2GB", "deep", "alias-bomb"])
def test_a_scenario_rewritten_by_the_report_is_read_by_the_same_reader(tmp_path, kind):
    """read_scenario_data (the hardware loop's read of a scenario) has load_scenario's limits."""
    from sea_fmu.cosim.scenario.load import read_scenario_data
    from sea_fmu.cosim.scenario.schema import ScenarioError

    if kind in SPECIAL:
        path, words = special_file(tmp_path, kind), SPECIAL_WORDS[kind]
    else:
        path = tmp_path / f"{kind}.yaml"
        if kind == "deep":
            path.write_text(MINI + "x: " + "[" * 60 + "]" * 60 + "\n")
            words = "MAX_YAML_DEPTH"
        else:
            lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
            lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
            path.write_text(MINI + "\n".join(lines) + "\n")
            words = "MAX_YAML_NODES"
    with pytest.raises(ScenarioError) as info:
        read_scenario_data(path)
    assert str(path) in info.value.problems[0] and words in info.value.problems[0]
    assert read_scenario_data(_write(tmp_path / "ok.yaml", MINI))["name"] == "mini"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder"])
def test_rig_refuses_a_special_key_file(tmp_path, kind):
    path = special_file(tmp_path, kind, ".key")
    assert_refused(cli("rig", "--fast", "--wait", "1", "--key-file", str(path)),
                   f"key file {path}: not a regular file")
