"""sim.schema.configfile: YAML -> pydantic, errors as FILE:LINE: key: message (got value), all at
once."""

from pathlib import Path

import pytest
from pydantic import Field, model_validator

from sim.schema.configfile import ConfigError, KeyProblems, StrictModel, load_model, parse_model


class Inner(StrictModel):
    gain: float = Field(gt=0)
    names: list[str] = Field(default_factory=list)


class Outer(StrictModel):
    name: str
    inner: Inner
    items: list[Inner] = Field(default_factory=list)
    count: int = 1

    @model_validator(mode="after")
    def _count_matches(self) -> "Outer":
        if self.count != len(self.items):
            raise KeyProblems([(("count",), f"expected {len(self.items)} (one per item)",
                                self.count)])
        return self


GOOD = """\
name: demo
inner:
  gain: 2.5
  names: [a, b]
items:
  - gain: 1
count: 1
"""


def problems_of(text: str) -> list[str]:
    with pytest.raises(ConfigError) as info:
        parse_model(text, Outer, source="demo.yaml")
    return info.value.problems


def test_parses_a_valid_file_into_a_frozen_model() -> None:
    got = parse_model(GOOD, Outer, source="demo.yaml")
    assert got.inner.gain == 2.5 and got.inner.names == ["a", "b"] and got.items[0].gain == 1
    with pytest.raises(ValueError, match="frozen"):
        got.name = "other"  # type: ignore[misc]


def test_config_error_is_a_value_error_with_a_summary_line() -> None:
    err = ConfigError("f.yaml", ["f.yaml:1: a: bad", "f.yaml:2: b: bad"])
    assert isinstance(err, ValueError)
    assert str(err).splitlines() == ["f.yaml: 2 error(s)", "f.yaml:1: a: bad", "f.yaml:2: b: bad"]


# (YAML text, the expected problems in order: each names the file, the line and the key)
BAD = [
    (GOOD.replace("gain: 2.5", "gain: -1"),
     ["demo.yaml:3: inner.gain: Input should be greater than 0 (got -1)"]),
    (GOOD.replace("  - gain: 1", "  - gain: 1\n    colour: red"),
     ["demo.yaml:7: items[0].colour: unknown key (got 'red')"]),
    (GOOD.replace("name: demo\n", ""),
     ["demo.yaml:1: name: Field required"]),
    (GOOD.replace("  gain: 2.5\n", ""),
     ["demo.yaml:3: inner.gain: Field required"]),  # a missing key: the first line of its parent
    (GOOD.replace("names: [a, b]", "names: [a, b]\n  gain: 3"),
     ["demo.yaml:5: inner.gain: duplicate key"]),
    (GOOD.replace("count: 1", "count: 2"),
     ["demo.yaml:7: count: expected 1 (one per item) (got 2)"]),  # KeyProblems: the key's line
    (GOOD.replace("count: 1", "count: many"),
     ["demo.yaml:7: count: Input should be a valid integer, unable to parse string as an "
      "integer (got 'many')"]),
    ("name: demo\ninner: {gain: 1\n", ["demo.yaml:3: invalid YAML: expected ',' or '}', but got "
                                       "'<stream end>'"]),
    ("", ["demo.yaml:1: (top level): the file is empty"]),
    ("- a\n- b\n", ["demo.yaml:1: (top level): Input should be a valid dictionary or instance of "
                    "Outer (got ['a', 'b'])"]),
]


@pytest.mark.parametrize(("text", "expected"), BAD)
def test_bad_input_names_file_line_and_key(text: str, expected: list[str]) -> None:
    assert problems_of(text) == expected


def test_all_problems_of_a_file_at_once() -> None:
    text = """\
name: demo
name: again
inner:
  gain: 0
  colour: red
items:
  - gain: -2
  - {}
"""
    assert problems_of(text) == [
        "demo.yaml:2: name: duplicate key",
        "demo.yaml:4: inner.gain: Input should be greater than 0 (got 0)",
        "demo.yaml:5: inner.colour: unknown key (got 'red')",
        "demo.yaml:7: items[0].gain: Input should be greater than 0 (got -2)",
        "demo.yaml:8: items[1].gain: Field required",
    ]


def test_load_model_reads_a_file_and_names_it(tmp_path: Path) -> None:
    path = tmp_path / "demo.yaml"
    path.write_text(GOOD.replace("gain: 2.5", "gain: -1"), encoding="utf-8")
    with pytest.raises(ConfigError, match=rf"{path}:3: inner.gain: Input should be greater"):
        load_model(path, Outer)
    path.write_text(GOOD, encoding="utf-8")
    assert load_model(path, Outer).name == "demo"


def test_load_model_unreadable_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=rf"{missing}: cannot read: No such file"):
        load_model(missing, Outer)


# -- hostile input: refused with FILE:LINE: message, before anything is expanded ------------------

def _laughs(levels: int) -> str:
    """"Billion laughs": each level an alias list of nine of the level before (9**levels)."""
    lines = ["name: &l0 lol", "inner: {gain: 1}", "count: 0"]
    lines += [f"x{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("text", "expected"), [
    (_laughs(5), "demo.yaml:8: the file stands for more than 10000 values (aliases count their "
                 "anchor's values each time they are used)"),
    (_laughs(9), "demo.yaml:8: the file stands for more than 10000 values (aliases count their "
                 "anchor's values each time they are used)"),   # 387 million: refused as fast
    ("name: demo\ninner: &a {gain: 1, names: [*a]}\n",
     "demo.yaml:2: recursive alias *a (used inside its own anchor &a)"),
    ("name: demo\ninner: " + "[" * 100_000 + "]" * 100_000 + "\n",
     "demo.yaml:2: nested deeper than 64 levels"),
    ("name: demo\ninner:\n" + "".join(" " * i + "- \n" for i in range(1, 200)),
     "demo.yaml:66: nested deeper than 64 levels"),
    ("name: !!python/name:os.system\ninner: {gain: 1}\ncount: 0\n",
     "demo.yaml:1: name: unsupported tag !!python/name:os.system (only plain values, lists and "
     "mappings are read)"),
    ("name: demo\ninner: !!python/object:os.system {gain: 1}\n",
     "demo.yaml:2: inner: unsupported tag !!python/object:os.system (only plain values, lists "
     "and mappings are read)"),
    ("base: &b {gain: 1}\ninner:\n  <<: *b\n",
     "demo.yaml:3: inner: unsupported tag !!merge (only plain values, lists and mappings are "
     "read)"),
    ("name: demo\ncount: !!int many\n", "demo.yaml:2: count: cannot read 'many' as !!int"),
    ("name: demo\n? [a, b]\n: 1\n",
     "demo.yaml:2: (top level): a key must be a plain value, not a list or mapping"),
    ("name: demo\ninner: a\x00b\n", "demo.yaml:2: invalid YAML: unacceptable character #x0000: "
                                    "special characters are not allowed"),
])
def test_hostile_yaml_is_refused_at_its_line(text: str, expected: str) -> None:
    assert problems_of(text) == [expected]


def test_aliases_within_the_budget_are_read() -> None:
    text = "name: demo\ninner: &i {gain: 1, names: [a]}\nitems: [*i, *i]\ncount: 2\n"
    got = parse_model(text, Outer, source="demo.yaml")
    assert [i.names for i in got.items] == [["a"], ["a"]]
    first = problems_of(_laughs(3))[0]   # 9**3 values: read, then validated
    assert first.startswith("demo.yaml:4: x1: unknown key (got ['lol', 'lol', ")


def test_a_file_larger_than_1_mib_is_not_read(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    with path.open("w") as f:
        f.write("name: demo\ndescription: ")
        f.truncate(50 << 20)   # 50 MB (sparse)
    with pytest.raises(ConfigError) as info:
        load_model(path, Outer)
    assert info.value.problems == [f"{path}:1: the file is {50 << 20} bytes; a configuration "
                                   "file has at most 1048576 (1 MiB)"]
    with pytest.raises(ConfigError, match=r"<string>:1: the file is 1048577 bytes"):
        parse_model("#" * (1 << 20) + "\n", Outer)


def test_a_file_that_is_not_utf8_is_refused_naming_line_and_byte(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: demo\ninner: {gain: 1}\n# café\n".encode("latin-1"))
    with pytest.raises(ConfigError) as info:
        load_model(path, Outer)
    assert info.value.problems == [f"{path}:3: not UTF-8 text (byte 0xe9 at column 6); save the "
                                   "file as UTF-8"]
