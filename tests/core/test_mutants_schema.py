"""The configuration mechanism's refusals, message by message (lapservo.schema): what a user
reads for each kind of bad value, unknown key, bad table or bad file. Written for the mutants
that survived scripts/mutation.sh (docs/reliability.md, "Mutation testing")."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import pytest

from lapservo.schema import (
    ConfigError,
    check_fields,
    from_dict,
    param,
    read_toml,
    section,
    walk_params,
)


@dataclass(frozen=True)
class Inner:
    k: int = param(1, range=(0, 5))


@section
@dataclass(frozen=True)
class Sec:
    """A section with one key of each kind."""

    x: float = param(1.0, range=(0.0, 2.0), doc="a number")
    n: int = param(3, range=(1, 10))
    flag: bool = param(True)
    mode: str = param("a", choices=("a", "b"))
    pair: tuple[float, float] = param((0.0, 1.0), length=2, range=(-1.0, 1.0))
    fixed: tuple[int, str] = param((1, "s"))
    table: dict = param({})
    maybe: float | None = param(None)
    sub: Inner = param(Inner())
    items: list[Inner] = param([])

    def __post_init__(self) -> None:
        if self.n == 7:
            raise ValueError("n = 7 is unlucky")


def _err(data: dict) -> str:
    with pytest.raises(ConfigError) as ei:
        from_dict(Sec, data, src="f.toml", prefix="sec")
    return str(ei.value)


@pytest.mark.parametrize("data,msg", [
    ({"x": 3.0}, "f.toml: key 'sec.x' = 3.0 is out of range; allowed [0.0, 2.0]"),
    ({"x": "1"}, "f.toml: key 'sec.x' must be a number, got '1'"),
    ({"x": True}, "f.toml: key 'sec.x' must be a number, got True"),
    ({"x": float("nan")}, "f.toml: key 'sec.x' must be a finite number, got nan"),
    ({"n": 1.0}, "f.toml: key 'sec.n' must be an integer, got 1.0"),
    ({"n": 0}, "f.toml: key 'sec.n' = 0 is out of range; allowed [1, 10]"),
    ({"flag": 1}, "f.toml: key 'sec.flag' must be true or false, got 1"),
    ({"mode": "c"}, "f.toml: key 'sec.mode' = 'c' is not allowed; choose one of ('a', 'b')"),
    ({"mode": 1}, "f.toml: key 'sec.mode' must be a string, got 1"),
    ({"pair": 1.0}, "f.toml: key 'sec.pair' must be an array, got 1.0"),
    ({"pair": [0.0]}, "f.toml: key 'sec.pair' must have 2 elements, got 1"),
    ({"pair": [0.0, 1.5]}, "f.toml: key 'sec.pair[1]' = 1.5 is out of range; allowed [-1.0, 1.0]"),
    ({"fixed": [1]}, "f.toml: key 'sec.fixed' must have 2 elements, got [1]"),
    ({"fixed": [1, 2]}, "f.toml: key 'sec.fixed[1]' must be a string, got 2"),
    ({"table": [1]}, "f.toml: key 'sec.table' must be a table, got [1]"),
    ({"sub": 3}, "f.toml: [sec.sub] must be a table, got 3"),
    ({"sub": {"k": 9}}, "f.toml: key 'sec.sub.k' = 9 is out of range; allowed [0, 5]"),
    ({"sub": {"q": 1}}, "f.toml: unknown key 'sec.sub.q'; allowed keys in [sec.sub]: k"),
    ({"items": {"k": 1}}, "f.toml: 'sec.items' must be an array of tables ([[sec.items]])"),
    ({"items": [{"k": 1}, 2]}, "f.toml: 'sec.items[1]' must be a table"),
    ({"items": [{"k": 6}]}, "f.toml: key 'sec.items[0].k' = 6 is out of range; allowed [0, 5]"),
    ({"n": 7}, "f.toml: [sec] n = 7 is unlucky"),
    ({"zz": 1}, "f.toml: unknown key 'sec.zz'; allowed keys in [sec]: x, n, flag, mode, pair, "
                "fixed, table, maybe, sub, items"),
])
def test_each_refusal_names_the_file_the_dotted_key_and_what_is_allowed(data, msg):
    assert _err(data) == msg


def test_valid_values_are_normalised():
    s = from_dict(Sec, {"x": 1, "pair": [0, 1], "maybe": 2, "table": {"a": 1},
                        "sub": {"k": 2}, "items": [{"k": 3}]}, src="f.toml", prefix="sec")
    assert s.x == 1.0 and isinstance(s.x, float) and s.pair == (0.0, 1.0)
    assert isinstance(s.pair, tuple) and s.maybe == 2.0 and s.table == {"a": 1}
    assert s.sub == Inner(2) and s.items == [Inner(3)] and s.fixed == (1, "s")
    assert from_dict(Sec, {"maybe": None}, "f.toml").maybe is None
    # at the top level the error says so
    with pytest.raises(ConfigError, match=re.escape("f.toml: unknown key 'q'; allowed keys in "
                                                    "the top level: k") + "$"):
        from_dict(Inner, {"q": 1}, src="f.toml")
    assert from_dict(Inner, {"q": 1, "k": 2}, src="f.toml", ignore=frozenset({"q"})) == Inner(2)


def test_direct_construction_is_checked_too_naming_the_class():
    with pytest.raises(ConfigError, match=re.escape(
            "Sec: key 'x' = 5.0 is out of range; allowed [0.0, 2.0]") + "$"):
        Sec(x=5.0)
    with pytest.raises(ValueError, match="^n = 7 is unlucky$"):  # the class's own check still runs
        Sec(n=7)
    assert Sec(x=1).x == 1.0 and isinstance(Sec(x=1).x, float)

    @dataclass
    class Loose:
        n: int = param(1, range=(0, 2))

    obj = Loose(n=5)
    with pytest.raises(ConfigError, match=re.escape("here: key 'n' = 5 is out of range")):
        check_fields(obj, "here")


def test_list_and_dict_defaults_are_copied_per_instance_with_their_metadata():
    a, b = Sec(), Sec()
    assert a.table == {} and a.table is not b.table and a.items is not b.items
    f = {f.name: f for f in dataclasses.fields(Sec)}
    assert f["x"].metadata["doc"] == "a number" and f["x"].metadata["range"] == (0.0, 2.0)
    assert f["mode"].metadata["choices"] == ("a", "b") and f["pair"].metadata["length"] == 2
    assert f["n"].metadata["doc"] == "" and f["n"].metadata["choices"] is None


def test_walk_params_yields_every_leaf_with_its_dotted_key():
    keys = [k for k, _, _ in walk_params(Sec, "sec")]
    assert keys == ["sec.x", "sec.n", "sec.flag", "sec.mode", "sec.pair", "sec.fixed",
                    "sec.table", "sec.maybe", "sec.sub.k", "sec.items"]


def test_read_toml_names_the_file_and_what_is_wrong(tmp_path):
    with pytest.raises(ConfigError, match=re.escape(f"{tmp_path / 'no.toml'}: configuration "
                                                    "file not found") + "$"):
        read_toml(tmp_path / "no.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("x = = 1\n")
    with pytest.raises(ConfigError, match="^" + re.escape(f"{bad}: invalid TOML: ")):
        read_toml(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"x = '\xff'\n")
    with pytest.raises(ConfigError, match="^" + re.escape(f"{binary}: not a UTF-8 text file: ")):
        read_toml(binary)
    good = tmp_path / "good.toml"
    good.write_text("x = 1\n")
    assert read_toml(good) == ({"x": 1}, str(good))


def test_base_dir_is_no_key_and_fields_not_in_init_are_no_parameters():
    from lapservo.config import SceneConfig

    with pytest.raises(ConfigError) as ei:
        from_dict(SceneConfig, {"base_dir": "/tmp"})
    msg = str(ei.value)
    assert msg.startswith("<dict>: unknown key 'base_dir'; allowed keys in the top level: name, ")
    assert "base_dir" not in msg.partition("allowed keys")[2]
    assert "base_dir" not in [k for k, _, _ in walk_params(SceneConfig)]

    @dataclass(frozen=True)
    class WithDerived:
        a: int = param(1)
        derived: int = dataclasses.field(default=0, init=False)
        b: int = param(2)

    assert [k for k, _, _ in walk_params(WithDerived)] == ["a", "b"]


@section
@dataclass(frozen=True)
class Cross:
    """A section whose own check raises a ConfigError in check_fields' style."""

    lo: float = param(0.0)
    hi: float = param(1.0)

    def __post_init__(self) -> None:
        if self.hi < self.lo:
            raise ConfigError(f"Cross: key 'hi' = {self.hi} must be >= lo = {self.lo}")


def test_a_sections_own_refusal_is_renamed_to_the_file_and_table():
    with pytest.raises(ConfigError, match=re.escape("f.toml: [a.b] key 'hi' = 0.0 must be >= lo = "
                                                    "1.0") + "$"):
        from_dict(Cross, {"lo": 1.0, "hi": 0.0}, src="f.toml", prefix="a.b")
    with pytest.raises(ConfigError, match=re.escape("f.toml: [top level] key 'hi' = 0.0 must be "
                                                    ">= lo = 1.0") + "$"):
        from_dict(Cross, {"lo": 1.0, "hi": 0.0}, src="f.toml")
    with pytest.raises(ConfigError, match=re.escape("f.toml: [top level] n = 7 is unlucky") + "$"):
        from_dict(Sec, {"n": 7}, src="f.toml")


def test_an_optional_value_is_checked_against_its_type_naming_the_file():
    assert _err({"maybe": "x"}) == "f.toml: key 'sec.maybe' must be a number, got 'x'"


def test_direct_construction_checks_the_fields_after_one_outside_init():
    @section
    @dataclass(frozen=True)
    class WithDerived:
        a: int = param(1)
        derived: int = dataclasses.field(default=0, init=False)
        b: int = param(2, range=(0, 3))

    with pytest.raises(ConfigError, match=re.escape("WithDerived: key 'b' = 9 is out of range")):
        WithDerived(b=9)


def test_an_unsupported_field_type_is_a_programming_error_naming_it():
    from lapservo.schema import convert

    with pytest.raises(TypeError, match=r"^unsupported config field type complex for k$"):
        convert(1, complex, "k", "s", {})
    with pytest.raises(TypeError, match=r"^unsupported config field type 3\.5 for k$"):
        convert(1, 3.5, "k", "s", {})  # no __name__: its str()


def test_variable_length_arrays_check_their_elements_type():
    from lapservo.schema import convert

    assert convert([1, 2.5], tuple[float, ...], "k", "s", {}) == (1.0, 2.5)
    with pytest.raises(ConfigError, match=r"^s: key 'k\[0\]' must be a number, got 'a'$"):
        convert(["a"], tuple[float, ...], "k", "s", {})
    with pytest.raises(ConfigError, match=r"^s: key 'k\[0\]' must be an integer, got 1\.5$"):
        convert([1.5], list[int], "k", "s", {})


# --- param and section called at test time ---------------------------------------------------
# The configuration classes above and in lapservo.config are built at import, before a mutant is
# switched on, so these tests call `param` and `section` themselves: a field's metadata and the
# construction-time checks of a class decorated here, not of one decorated at import.


def test_param_stores_its_metadata_under_the_names_check_fields_reads():
    f = param(1.5, range=(0.0, 2.0), choices=None, length=None, doc="a number")
    assert f.default == 1.5 and f.default_factory is dataclasses.MISSING
    assert dict(f.metadata) == {"range": (0.0, 2.0), "choices": None, "length": None,
                                "doc": "a number"}
    g = param("a", choices=("a", "b"), length=None)
    assert dict(g.metadata) == {"range": None, "choices": ("a", "b"), "length": None, "doc": ""}
    h = param((0, 0), length=2)
    assert h.metadata["length"] == 2 and h.default == (0, 0)


def test_param_copies_a_list_or_dict_default_for_every_instance():
    for default in ([1, 2], {"k": [3]}):
        f = param(default, length=2, doc="mutable")
        assert f.default is dataclasses.MISSING
        assert dict(f.metadata) == {"range": None, "choices": None, "length": 2, "doc": "mutable"}
        made = f.default_factory()
        assert made == default and made is not default and type(made) is type(default)
    # and on a real class: two instances never share the list
    @section
    @dataclass(frozen=True)
    class WithList:
        xs: list[int] = param([1, 2])

    a, b = WithList(), WithList()
    assert a.xs == [1, 2] and a.xs is not b.xs


def test_section_checks_fields_then_runs_the_classes_own_check_on_the_instance():
    seen = []

    @dataclass(frozen=True)
    class Own:
        x: float = param(1.0, range=(0.0, 2.0))

        def __post_init__(self):
            seen.append(self.x)
            if self.x == 1.25:
                raise ConfigError("x: own cross-field check")

    S = section(Own)
    assert S(1.5).x == 1.5 and seen == [1.5]  # own check ran once, with the instance
    with pytest.raises(ConfigError, match=r"'x' = 3\.0 is out of range"):
        S(3.0)
    assert seen == [1.5]  # the field check comes first: the own check never saw 3.0
    with pytest.raises(ConfigError, match="own cross-field check"):
        S(1.25)


def test_section_adds_the_check_to_a_class_without_its_own_and_keeps_positional_args():
    @dataclass(frozen=True)
    class Bare:
        """Bare's doc."""

        x: float = param(1.0, range=(0.0, 2.0))
        n: int = param(2, range=(1, 5))

    init = Bare.__init__
    S = section(Bare)
    got = S(1.5, 4)
    assert (got.x, got.n) == (1.5, 4)
    assert S(n=3).n == 3
    with pytest.raises(ConfigError, match="'n' = 9 is out of range"):
        S(1.0, 9)
    with pytest.raises(ConfigError, match=r"'x' = 5\.0 is out of range"):
        S(5.0)
    assert S.__init__.__wrapped__ is init and S.__init__.__doc__ == init.__doc__
