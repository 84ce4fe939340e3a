"""Validated YAML configuration files: YAML text -> typed pydantic model, errors with file and line.

Part of the bottom package `sim.schema` (every layer loads configuration files: `rig.config`, the
plant and model files of `sim`, the emulator's bus file).

Every problem of a file is reported at once, each as ``FILE:LINE: key.path: message (got VALUE)``.
Unknown keys are rejected by the models (`StrictModel`), duplicate keys by the loader.

Hostile input is refused fast, as `FILE:LINE: message`, before it is expanded: a file larger than
`MAX_BYTES` (not read further), text that is not UTF-8, standing for more than `MAX_VALUES` values
through aliases, a recursive alias, nesting deeper than `MAX_DEPTH`, and any tag but YAML's plain
ones (`!!python/...`, `!!binary`, merge keys `<<`). Every configuration file of the project (the
campaign, plant, model and bus files) is read here (`read_text`, `load_model`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

__all__ = ["MAX_BYTES", "MAX_DEPTH", "MAX_VALUES", "ConfigError", "KeyProblems", "StrictModel",
           "load_model", "located", "parse_data", "parse_model", "read_text"]

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base of every configuration model: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class ConfigError(ValueError):
    """A configuration file is invalid; `problems` holds one line per error."""

    def __init__(self, source: str, problems: list[str]) -> None:
        self.source = source
        self.problems = problems
        super().__init__(f"{source}: {len(problems)} error(s)\n" + "\n".join(problems))


Path_ = tuple[str | int, ...]


class KeyProblems(ValueError):
    """Raised by a model validator for problems at keys below the model it validates.

    Each problem (key path relative to that model, message, offending value) is reported at the
    line of its own key; a plain ValueError would be reported at the model's key, with the whole
    mapping as the value.
    """

    def __init__(self, problems: list[tuple[Path_, str, Any]]) -> None:
        self.problems = problems
        super().__init__("; ".join(f"{_dotted(path)}: {message}" for path, message, _ in problems))


MAX_BYTES = 1 << 20
"""The largest configuration file read: 1 MiB (the project's files are a few KB)."""
MAX_VALUES = 10_000
"""The most values (mappings, lists, scalars, keys) a file may stand for, an alias counting its
anchor's values each time it is used: a few nested aliases can otherwise stand for billions
("billion laughs"). The project's largest file has about 200; 10 000 read in about half a
second."""
MAX_DEPTH = 64
"""The deepest nesting of mappings and lists read."""

_STANDARD_TAGS = frozenset(f"tag:yaml.org,2002:{t}" for t in
                           ("null", "bool", "int", "float", "str", "timestamp", "seq", "map"))
"""The tags read: those the safe loader gives plain values, lists and mappings."""


class _Loader(yaml.SafeLoader):
    """The safe loader with a bounded composer: more than `MAX_VALUES` values (through aliases),
    an alias inside its own anchor or nesting deeper than `MAX_DEPTH` raise `ConfigError` at the
    line where it happens, before anything is expanded. Constructs scalars only."""

    def __init__(self, text: str, source: str) -> None:
        super().__init__(text)
        self.source = source
        self.values = 0
        self.depth = 0
        self.sizes: dict[int, int] = {}   # id of a composed anchored node -> values it stands for

    def fetch_flow_collection_start(self, TokenClass: type[yaml.Token]) -> None:
        """The scanner's `[` or `{`: refused past `MAX_DEPTH` already while scanning (the
        scanner looks ahead over every open bracket, at a cost growing as their number squared)."""
        if self.flow_level >= MAX_DEPTH:
            line = self.get_mark().line + 1
            raise ConfigError(self.source, [f"{self.source}:{line}: nested deeper than "
                                            f"{MAX_DEPTH} levels"])
        super().fetch_flow_collection_start(TokenClass)

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            target = self.anchors.get(event.anchor)
            if target is not None:  # (an undefined alias: the composer's own error)
                size = self.sizes.get(id(target))
                if size is None:
                    self._refuse(event, f"recursive alias *{event.anchor} (used inside its own "
                                        f"anchor &{event.anchor})")
                self._count(size, event)
            return super().compose_node(parent, index)
        self.depth += 1
        if self.depth > MAX_DEPTH:
            self._refuse(event, f"nested deeper than {MAX_DEPTH} levels")
        before = self.values
        node = super().compose_node(parent, index)
        self.depth -= 1
        self._count(1, event)
        if event.anchor is not None:
            self.sizes[id(node)] = self.values - before
        return node

    def _count(self, values: int, event: yaml.Event) -> None:
        self.values += values
        if self.values > MAX_VALUES:
            self._refuse(event, f"the file stands for more than {MAX_VALUES} values (aliases "
                                "count their anchor's values each time they are used)")

    def _refuse(self, event: yaml.Event, message: str) -> None:
        line = event.start_mark.line + 1
        raise ConfigError(self.source, [f"{self.source}:{line}: {message}"])


class _Builder:
    """Turns a composed YAML node into plain data, recording the 1-based line of every key path;
    `duplicates` and `refused` (unsupported tags, keys that are not plain values) collect
    problems as `FILE:LINE: key: message`."""

    def __init__(self, loader: _Loader, source: str) -> None:
        self.loader, self.source = loader, source
        self.lines: dict[Path_, int] = {}
        self.duplicates: list[str] = []
        self.refused: list[str] = []

    def build(self, node: yaml.Node, path: Path_ = ()) -> Any:
        """The data of `node`, found at key path `path`."""
        self.lines[path] = node.start_mark.line + 1
        if isinstance(node, yaml.ScalarNode) or node.tag not in _STANDARD_TAGS:
            return self._scalar(node, path)
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, (*path, i)) for i, v in enumerate(node.value)]
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                self._refuse(key_node, path, "a key must be a plain value, not a list or mapping")
                continue
            key = self._scalar(key_node, path)
            if key in out:
                self.duplicates.append(f"{self.source}:{key_node.start_mark.line + 1}: "
                                       f"{_dotted((*path, key))}: duplicate key")
            out[key] = self.build(value_node, (*path, key))
        return out

    def _scalar(self, node: yaml.Node, path: Path_) -> Any:
        """A plain value with the safe loader's implicit types (int, float, bool, null)."""
        if node.tag not in _STANDARD_TAGS:
            return self._refuse(node, path, f"unsupported tag {_short(node.tag)} (only plain "
                                            "values, lists and mappings are read)")
        try:
            return self.loader.construct_object(node, deep=True)
        except (yaml.YAMLError, ValueError, TypeError, OverflowError):
            return self._refuse(node, path, f"cannot read {node.value!r} as {_short(node.tag)}")

    def _refuse(self, node: yaml.Node, path: Path_, message: str) -> None:
        self.refused.append(f"{self.source}:{node.start_mark.line + 1}: {_dotted(path)}: "
                            f"{message}")


def _short(tag: str) -> str:
    """`tag:yaml.org,2002:python/name:os.system` -> `!!python/name:os.system`."""
    return tag.replace("tag:yaml.org,2002:", "!!")


def _dotted(path: Path_) -> str:
    """`("a", 0, "b")` -> `"a[0].b"`."""
    text = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")
    return text or "(top level)"


def _line_of(path: Path_, lines: dict[Path_, int]) -> int:
    """Line of the deepest existing prefix of `path` (a missing key points at its parent)."""
    for n in range(len(path), -1, -1):
        if path[:n] in lines:
            return lines[path[:n]]
    return 1


def _parse(text: str, source: str) -> tuple[Any, _Builder]:
    """YAML `text` read within the limits (size, aliases, nesting, tags) into plain data, and the
    builder that knows each key's line; `ConfigError` for an empty, broken or hostile text."""
    _check_size(source, len(text.encode()))
    loader: _Loader | None = None
    try:
        loader = _Loader(text, source)   # (checks that every character is printable)
        node = loader.get_single_node()
        if node is None:
            raise ConfigError(source, [f"{source}:1: (top level): the file is empty"])
        builder = _Builder(loader, source)
        data = builder.build(node)
    except yaml.YAMLError as exc:
        line, problem = _yaml_problem(exc, text)
        raise ConfigError(source, [f"{source}:{line}: invalid YAML: {problem}"]) from None
    finally:
        if loader is not None:
            loader.dispose()
    if builder.refused:
        raise ConfigError(source, builder.duplicates + builder.refused)
    return data, builder


def parse_data(text: str, source: str = "<string>") -> Any:
    """YAML `text` as plain data (dicts, lists, scalars), read within the same limits as every
    configuration file (a run file's configuration copy, say); `ConfigError` names the line.
    Duplicate keys are refused as in `parse_model`."""
    data, builder = _parse(text, source)
    if builder.duplicates:
        raise ConfigError(source, builder.duplicates)
    return data


def parse_model(text: str, model: type[M], source: str = "<string>") -> M:
    """Parse YAML `text` into `model`; raise `ConfigError` listing every problem of the text."""
    data, builder = _parse(text, source)
    lines = builder.lines
    problems = list(builder.duplicates)
    try:
        result = model.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors(include_url=False):
            loc = tuple(p for p in err["loc"] if not _is_union_tag(p))
            cause = err.get("ctx", {}).get("error")
            if isinstance(cause, KeyProblems):
                for sub, message, value in cause.problems:
                    key = (*loc, *sub)
                    problems.append(f"{source}:{_line_of(key, lines)}: {_dotted(key)}: "
                                    f"{message} (got {value!r})")
                continue
            got = "" if err["type"] == "missing" else f" (got {err['input']!r})"
            msg = err["msg"]
            if err["type"] == "extra_forbidden":
                msg = "unknown key"
            problems.append(f"{source}:{_line_of(loc, lines)}: {_dotted(loc)}: {msg}{got}")
        raise ConfigError(source, problems) from None
    if problems:
        raise ConfigError(source, problems)
    return result


def located(text: str, source: str,
            problems: Sequence[tuple[tuple[str | int, ...], str, object]]) -> ConfigError:
    """The `ConfigError` of problems found after parsing (against another file, say), each as
    (key path, message, value), located on the lines of `text` as `parse_model` locates its
    own."""
    _, builder = _parse(text, source)
    return ConfigError(source, [f"{source}:{_line_of(key, builder.lines)}: {_dotted(key)}: "
                                f"{message} (got {value!r})" for key, message, value in problems])


def _is_union_tag(part: str | int) -> bool:
    """pydantic inserts model names into error locations of unions; they are not YAML keys."""
    return isinstance(part, str) and (part[:1].isupper() or part.startswith("function-"))


def _yaml_problem(exc: yaml.YAMLError, text: str) -> tuple[int, str]:
    """The 1-based line and the message of a YAML error (a reader's error, about a character
    that YAML does not allow, has a position, not a mark)."""
    if isinstance(exc, yaml.reader.ReaderError):
        line = text[:exc.position].count("\n") + 1 if isinstance(exc.position, int) else 1
        code = exc.character if isinstance(exc.character, int) else ord(exc.character)
        return line, f"unacceptable character #x{code:04x}: {exc.reason}"
    mark = getattr(exc, "problem_mark", None)
    return (mark.line + 1 if mark is not None else 1), str(getattr(exc, "problem", None) or exc)


def _check_size(source: str, size: int) -> None:
    if size > MAX_BYTES:
        raise ConfigError(source, [f"{source}:1: the file is {size} bytes; a configuration file "
                                   f"has at most {MAX_BYTES} (1 MiB)"])


def read_text(path: str | Path) -> str:
    """The text of the configuration file at `path`; `ConfigError` if it cannot be read, is
    larger than `MAX_BYTES` (not read further) or is not UTF-8 (naming the line)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)
            size = max(len(raw), os.fstat(f.fileno()).st_size)
    except OSError as exc:
        raise ConfigError(str(path), [f"{path}: cannot read: {exc.strerror}"]) from None
    if len(raw) > MAX_BYTES:
        _check_size(str(path), size)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - raw.rfind(b"\n", 0, exc.start)
        raise ConfigError(str(path), [
            f"{path}:{line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at column {column}); "
            "save the file as UTF-8"]) from None


def load_model(path: str | Path, model: type[M]) -> M:
    """Read the YAML file at `path` into `model`; errors name the file and line."""
    return parse_model(read_text(path), model, source=str(path))
