"""Reading a scenario: :func:`load_scenario` (a file) and :func:`parse_scenario` (text),
checked completely (schema, then cross-references)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import (
    ValidationError,
)

from sea_fmu.core.inputfile import InputFileError, read_text
from sea_fmu.cosim import limits

from .checks import apply_param_files, semantic_problems, semantic_problems_raw
from .location import by_line, fmt_loc, format_errors, line_map, load_yaml
from .schema import RENAMED, RENAMED_WHY, Scenario, ScenarioError


def parse_scenario(text: str, file: Path | None = None) -> Scenario:
    """Parse and validate a scenario from YAML ``text``; see :func:`load_scenario`.

    The text is limited to :data:`~sea_fmu.cosim.limits.MAX_SCENARIO_BYTES`, and
    its alias-expanded size and depth to ``MAX_YAML_NODES`` and ``MAX_YAML_DEPTH``
    (a recursive alias is refused), before anything walks it.
    """
    name = str(file) if file is not None else "<scenario>"
    data, node = load_yaml(text, name)
    if not isinstance(data, dict):
        raise ScenarioError([f"{name}:1: (top level): expected a mapping of scenario keys, "
                             f"got {type(data).__name__}"])
    dups: list = []
    lines = line_map(node, (), None, dups) if node is not None else {}
    problems = [f"{name}:{line}: {fmt_loc(path)}: duplicate key" for path, line in dups]
    notes, renamed = old_names(data, lines, name)
    problems += renamed
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        problems += format_errors(exc, file, lines, data)
        problems += semantic_problems_raw(data, file, lines)
        raise ScenarioError(by_line(problems)) from None
    scenario._file = file
    scenario._lines = lines
    scenario._notes = notes
    problems += apply_param_files(scenario)
    problems += semantic_problems(scenario)
    if problems:
        raise ScenarioError(by_line(problems))
    return scenario


def old_names(data: dict, lines: dict[tuple, int], name: str) -> tuple[list[str], list[str]]:
    """Read the old top-level key names (:data:`~.schema.RENAMED`) as the new ones, in place.

    ``data`` gets the new key and ``lines`` the new paths, so every message names the
    section by its new name at the file's line.

    Returns
    -------
    notes : list of str
        ``file:line: old: note`` for each old name the file used.
    problems : list of str
        ``file:line: old: ...`` for a file that gives both names (the old section is
        dropped, the new one checked).
    """
    notes, problems = [], []
    for old, new in RENAMED.items():
        if old not in data:
            continue
        line = lines.get((old,))
        if new in data:
            data.pop(old)
            problems.append(f"{name}:{line}: {old}: '{old}:' and '{new}:' are the same "
                            f"section ('{old}:' is its old name); give only '{new}:' "
                            f"(line {lines.get((new,))})")
            continue
        data[new] = data.pop(old)
        for loc in [k for k in lines if k[:1] == (old,)]:
            lines[(new, *loc[1:])] = lines.pop(loc)
        notes.append(f"{name}:{line}: {old}: '{old}:' is now called '{new}:' "
                     f"({RENAMED_WHY[old]}); read as '{new}:', rename it in the file")
    return notes, problems


def read_scenario_text(path: str | Path) -> str:
    """The text of a scenario file, read by the one reader of input files.

    A regular UTF-8 file of at most :data:`~sea_fmu.cosim.limits.MAX_SCENARIO_BYTES`
    (:func:`sea_fmu.core.inputfile.read_text`: a FIFO, a device or a folder is
    refused without blocking).

    Raises
    ------
    ScenarioError
        ``<path>: cannot be read: <why>``.
    """
    try:
        return read_text(path, limits.MAX_SCENARIO_BYTES, "MAX_SCENARIO_BYTES")
    except InputFileError as exc:
        raise ScenarioError([str(exc)]) from None


def read_scenario_data(path: str | Path) -> Any:
    """A scenario file as plain data (``yaml.safe_load`` of it), not validated.

    For code that rewrites a scenario (a checked one: :func:`load_scenario` it
    first); the file is read and parsed within the same limits as by
    :func:`load_scenario` (size, nodes after alias expansion, depth).

    Raises
    ------
    ScenarioError
        If the file cannot be read or is not YAML within the limits.
    """
    path = Path(path)
    data, _ = load_yaml(read_scenario_text(path), str(path))
    return data


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Listing every problem as ``file:line: path.to.field: message``.
    """
    path = Path(path)
    return parse_scenario(read_scenario_text(path), path)
