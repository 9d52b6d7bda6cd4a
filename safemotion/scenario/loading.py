"""Reading a scenario: the bounded YAML reader (:func:`parse_yaml`) and the loaders that
turn a file or a mapping into a :class:`~safemotion.scenario.result.Scenario` (schema, then
semantics)."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from safemotion.exceptions import SafemotionError, ScenarioError
from safemotion.model import RobotModel
from safemotion.scenario.errors import problem_line, schema_problems
from safemotion.scenario.result import Scenario
from safemotion.scenario.schema import ScenarioSpec
from safemotion.scenario.semantics import Semantics

#: Largest scenario file read [bytes] (the shipped ones are under 20 KiB).
MAX_FILE_BYTES: int = 1 << 20
#: Deepest nesting of collections in a scenario document, aliases expanded (the schema
#: needs 6: ``task.waypoints.<name>.rotation[i][j]``).
MAX_DEPTH: int = 32
#: Most nodes (scalars and collections) of a scenario document with every alias expanded
#: (the shipped ones have under 1,000).
MAX_NODES: int = 100_000

_STR_TAG = "tag:yaml.org,2002:str"
_MERGE_TAG = "tag:yaml.org,2002:merge"


class _LimitError(yaml.YAMLError):
    """The document exceeds one of the loader's limits (depth, expanded size)."""

    def __init__(self, what: str, expected: str, mark: Any) -> None:
        super().__init__(what)
        self.what, self.expected, self.mark = what, expected, mark


class _Loader(yaml.SafeLoader):
    """SafeLoader with limits, names read as written, ``1e-3`` read as a float, and duplicate
    keys recorded.

    Limits: PyYAML has none (no bound on alias expansion, nesting depth or size; its
    composer recurses once per nesting level), so a 10-line "billion laughs" file (aliases of
    aliases, 9**9 nodes once expanded) or a 2000-deep ``[[[...`` would exhaust memory, time
    or the Python stack further down (pydantic, error messages). The composer therefore
    counts, while it builds the node graph, the nodes of the document with every alias
    expanded (an alias costs the size of the node it names) and the nesting depth (through
    aliases too), and stops at :data:`MAX_NODES` and :data:`MAX_DEPTH`; the file size is
    bounded before parsing (:data:`MAX_FILE_BYTES`).

    Names: a plain mapping key that YAML 1.1 would resolve to a boolean, a number or null
    (``yes:``, ``no:``, ``on:``, ``010:`` (octal 8), ``1_000:``, ``1:30`` (base 60), ``~:``)
    is kept as the text written, and so are such items of ``task.sequence`` and the
    ``curve`` of a face: waypoint ``010`` is ``"010"``, not ``"8"``.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.duplicates: list[tuple[str, int]] = []
        self._depth = 0
        self._nodes = 0
        # per composed node: (expanded node count, expanded height); aliases reuse them
        self._sizes: dict[int, tuple[int, int]] = {}
        self._heights: list[int] = [0]

    def _too_deep(self) -> _LimitError:
        return _LimitError(
            f"collections nested deeper than {MAX_DEPTH} levels",
            f"at most {MAX_DEPTH} levels of nested lists and mappings",
            self.get_mark(),
        )

    def fetch_flow_collection_start(self, TokenClass: Any) -> None:  # noqa: N803 - PyYAML's name
        # the scanner looks ahead over every open "[" / "{" (possible simple keys): stop it
        # before the composer's depth count would, or a 2000-deep "[[[" costs a second
        if self.flow_level >= MAX_DEPTH:
            raise self._too_deep()
        super().fetch_flow_collection_start(TokenClass)  # type: ignore[misc]

    def add_indent(self, column: int) -> bool:
        added = bool(super().add_indent(column))  # type: ignore[misc]
        if len(self.indents) > MAX_DEPTH:
            raise self._too_deep()
        return added

    def _charge(self, count: int, height: int, mark: Any) -> None:
        self._nodes += count
        if self._nodes > MAX_NODES:
            raise _LimitError(
                f"the document expands to more than {MAX_NODES} nodes (aliases expanded)",
                f"a scenario of at most {MAX_NODES} nodes; fewer or no aliases",
                mark,
            )
        if self._depth + height > MAX_DEPTH:
            raise _LimitError(
                f"collections nested deeper than {MAX_DEPTH} levels"
                + (" (aliases expanded)" if height else ""),
                f"at most {MAX_DEPTH} levels of nested lists and mappings",
                mark,
            )
        self._heights[-1] = max(self._heights[-1], height)

    def compose_node(self, parent: Any, index: Any) -> Any:
        mark = self.peek_event().start_mark
        if self.check_event(yaml.AliasEvent):
            node = super().compose_node(parent, index)
            if id(node) not in self._sizes:  # the alias names a node still being composed
                raise _LimitError(
                    "an alias inside the collection it names (a recursive structure)",
                    "aliases of complete nodes only",
                    mark,
                )
            count, height = self._sizes[id(node)]
            self._charge(count, height, mark)
            return node
        self._depth += 1
        self._heights.append(0)
        before = self._nodes
        try:
            self._charge(1, 0, mark)
            node = super().compose_node(parent, index)
            height = 1 + self._heights[-1]
        finally:
            self._depth -= 1
            self._heights.pop()
        self._sizes[id(node)] = (self._nodes - before, height)
        self._heights[-1] = max(self._heights[-1], height)
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                if key in seen:
                    self.duplicates.append((str(key), key_node.start_mark.line + 1))
                seen.add(key)
            except TypeError:  # unhashable key: SafeLoader reports it
                pass
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _as_written(node: Any) -> None:
    """Retag a plain scalar that YAML 1.1 resolves to a non-string as the string written."""
    if isinstance(node, yaml.ScalarNode) and node.style is None and node.tag != _MERGE_TAG:
        node.tag = _STR_TAG


def _child(node: Any, key: str) -> Any:
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value == key:
                return v
    return None


def _names_as_written(root: Any) -> None:
    """Mapping keys everywhere, ``task.sequence`` items and faces' ``curve``: as written."""
    stack, seen = [root], set()
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                _as_written(k)
                stack.append(v)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
    sequence = _child(_child(root, "task"), "sequence")
    if isinstance(sequence, yaml.SequenceNode):
        for item in sequence.value:
            _as_written(item)
    pois = _child(root, "pois")
    for poi in pois.value if isinstance(pois, yaml.SequenceNode) else []:
        faces = _child(poi, "faces")
        for face in faces.value if isinstance(faces, yaml.SequenceNode) else []:
            curve = _child(face, "curve")
            if curve is not None:
                _as_written(curve)


def parse_yaml(text: str, source: str) -> tuple[Any, list[str]]:
    """The YAML document ``text`` as plain data, read the way scenario files are (names as
    written, ``1e-3`` a number, size and depth bounded, duplicate keys reported), and the
    problem lines of ``source`` (empty: the document is valid YAML within the bounds)."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, []
        _names_as_written(node)
        data = loader.construct_document(node)
    except _LimitError as exc:
        where = f"line {exc.mark.line + 1}" if exc.mark is not None else "(file)"
        return None, [problem_line(source, where, exc.what, exc.expected)]
    except RecursionError:  # pragma: no cover - the depth limit comes first
        return None, [problem_line(source, "(file)", "nested too deeply", "a flatter document")]
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        detail = f"{problem} at column {mark.column + 1}" if mark is not None else str(problem)
        context, cmark = getattr(exc, "context", None), getattr(exc, "context_mark", None)
        if context:
            detail += f" ({context}" + (
                f" started at line {cmark.line + 1})" if cmark is not None else ")"
            )
        return None, [problem_line(source, where, f"YAML syntax error: {detail}", "valid YAML")]
    finally:
        loader.dispose()
    problems = [
        problem_line(source, f"line {ln}", f"duplicate key {key!r}", "each key once per mapping")
        for key, ln in loader.duplicates
    ]
    return data, problems


# ----------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------


def scenario_hash(file_sha256: str, robot: RobotModel) -> str:
    """The scenario's ``hash``: the sha256 of the file's bytes, and for a robot built from a
    URDF (``robot.urdf``, ``robot.example_robot_data``) the sha256 of the file's digest and the
    URDF's, so that editing either makes plans again ("" stays "": not a file)."""
    if not file_sha256 or not robot.source_sha256:
        return file_sha256
    return hashlib.sha256(f"{file_sha256} urdf {robot.source_sha256}".encode()).hexdigest()


def _build(
    data: Any, source: str, path: Path | None, digest: str, base_dir: Path | None = None
) -> Scenario:
    if not isinstance(data, Mapping):
        what = "the document is empty" if data is None else f"got a {type(data).__name__}"
        raise ScenarioError(
            [
                problem_line(
                    source, "(top level)", what, "a mapping of scenario fields (name, robot, ...)"
                )
            ]
        )
    try:
        spec = ScenarioSpec.model_validate(dict(data))
    except ValidationError as exc:
        raise ScenarioError(schema_problems(exc, source)) from None
    if base_dir is None:
        base_dir = path.parent if path is not None else Path.cwd()
    sem = Semantics(spec, source, base_dir)
    sem.run()
    if sem.problems:
        raise ScenarioError(sem.problems)
    assert sem.robot is not None
    unloaded = sem.robot
    task = spec.task
    task_frame = task.frame or unloaded.tcp_frame
    robot = unloaded.with_payload(task_frame, float(task.payload_kg))
    seq = list(task.sequence)
    return Scenario(
        name=spec.name,
        path=path,
        hash=scenario_hash(digest, unloaded),
        spec=spec,
        robot=robot,
        curves=sem.curves,
        pois=sem.pois,
        task_frame=task_frame,
        waypoints=sem.waypoints,
        sequence=seq,
        segments=list(zip(seq[:-1], seq[1:], strict=True)),
        nominal_speed=float(task.nominal_speed),
        nominal_acceleration=float(task.nominal_acceleration),
        with_armature=bool(spec.robot.with_armature),
        seed=int(spec.seed),
        trocar=sem.trocar,
        q_home=np.asarray(robot.q_home, dtype=float).copy(),
        unloaded_robot=unloaded if robot is not unloaded else None,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file. Writes nothing.

    Args:
        path: The YAML file.

    Returns:
        The scenario.

    Raises:
        ScenarioError: The file cannot be read, is not valid YAML, or fails the schema or
            the semantic checks; ``problems`` holds one line per problem,
            ``<file>: <field.path>: <what is wrong> (expected <what was expected>)``.
    """
    path = Path(path)
    source = str(path)
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(
            [problem_line(source, "(file)", "no such file", "an existing scenario file")]
        ) from None
    except OSError as exc:
        raise ScenarioError(
            [
                problem_line(
                    source, "(file)", f"cannot read: {exc.strerror or exc}", "a readable file"
                )
            ]
        ) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(
            [
                problem_line(
                    source,
                    "(file)",
                    f"larger than {MAX_FILE_BYTES} bytes",
                    f"a scenario file of at most {MAX_FILE_BYTES // 1024} KiB",
                )
            ]
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            [problem_line(source, "(file)", f"not UTF-8 text ({exc.reason})", "a UTF-8 YAML file")]
        ) from None
    data, problems = parse_yaml(text, source)
    if problems:
        raise ScenarioError(problems)
    return _build(data, source, path, hashlib.sha256(raw).hexdigest())


def load_scenario_dict(
    data: Mapping[str, Any], source: str = "<dict>", base_dir: str | Path | None = None
) -> Scenario:
    """Validate and build a scenario from an already parsed mapping (same checks as a file).

    Args:
        data: The mapping (as ``yaml.safe_load`` of a scenario file would give).
        source: Name used in place of the file name in problem lines.
        base_dir: The folder that relative paths (``robot.urdf``, ``robot.package_dirs``) are
            relative to (default: the working directory).

    Returns:
        The scenario (``path`` None, ``hash`` "").

    Raises:
        ScenarioError: As :func:`load_scenario`.
    """
    return _build(data, source, None, "", None if base_dir is None else Path(base_dir))


def with_absolute_paths(data: Mapping[str, Any], base_dir: str | Path) -> dict[str, Any]:
    """A copy of a scenario mapping whose relative ``robot.urdf`` and ``robot.package_dirs``
    are made absolute against ``base_dir`` (the scenario file's folder): for a mapping that is
    loaded elsewhere (a study's points, :func:`load_scenario_dict` in a worker)."""
    out = dict(data)
    robot = out.get("robot")
    if not isinstance(robot, Mapping):
        return out
    robot = dict(robot)
    base = Path(base_dir)
    if isinstance(robot.get("urdf"), str):
        robot["urdf"] = str(base / robot["urdf"])
    dirs = robot.get("package_dirs")
    if isinstance(dirs, list):
        robot["package_dirs"] = [str(base / d) if isinstance(d, str) else d for d in dirs]
    out["robot"] = robot
    return out


def scenario_problems(path: str | Path) -> list[str]:
    """The problem lines of a scenario file; empty when it is valid.

    Args:
        path: The YAML file.

    Returns:
        One line per problem (see :func:`load_scenario`).
    """
    try:
        load_scenario(path)
    except ScenarioError as exc:
        return list(exc.problems)
    except SafemotionError as exc:  # pragma: no cover - a builder error not caught above
        return [problem_line(str(path), "(file)", str(exc), "a scenario the library can build")]
    return []
