"""Reading a scenario: :func:`load_scenario` (a file) and :func:`parse_scenario` (text),
checked completely (schema, then cross-references)."""

from __future__ import annotations

import errno
from pathlib import Path

from pydantic import (
    ValidationError,
)

from sea_fmu.core.sources import (
    read_regular_file,
)
from sea_fmu.cosim import limits

from .checks import apply_param_files, semantic_problems, semantic_problems_raw
from .location import by_line, fmt_loc, format_errors, line_map, load_yaml
from .schema import Scenario, ScenarioError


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
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        problems += format_errors(exc, file, lines, data)
        problems += semantic_problems_raw(data, file, lines)
        raise ScenarioError(by_line(problems)) from None
    scenario._file = file
    scenario._lines = lines
    problems += apply_param_files(scenario)
    problems += semantic_problems(scenario)
    if problems:
        raise ScenarioError(by_line(problems))
    return scenario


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
    try:
        text = read_regular_file(path, limits.MAX_SCENARIO_BYTES).decode("utf-8")
    except OSError as exc:
        why = exc.strerror or str(exc)
        if exc.errno == errno.EFBIG:
            why = f"larger than MAX_SCENARIO_BYTES = {limits.MAX_SCENARIO_BYTES} bytes"
        raise ScenarioError([f"{path}: cannot read: {why}"]) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{path}: not UTF-8 text ({exc.reason})"]) from None
    return parse_scenario(text, path)
