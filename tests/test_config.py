import dataclasses

import pytest

from uavjax.config import (
    ConfigError,
    apply_overrides,
    bounded,
    from_dict,
    load_yaml,
    parse_override,
    to_dict,
)


@dataclasses.dataclass(frozen=True)
class Inner:
    rate: float = bounded(0.5, 0.0, 1.0)
    mode: str = bounded("a", choices=("a", "b"))


@dataclasses.dataclass(frozen=True)
class Outer:
    count: int = bounded(3, 1)
    pair: tuple[float, float] = (1.0, 2.0)
    flag: bool = False
    inner: Inner = dataclasses.field(default_factory=Inner)


def test_defaults_and_nested_values():
    cfg = from_dict(Outer, {"count": 5, "pair": [3, 4], "inner": {"rate": 1}})
    assert cfg == Outer(count=5, pair=(3.0, 4.0), inner=Inner(rate=1.0))
    assert from_dict(Outer, {}) == Outer()
    assert to_dict(cfg)["pair"] == [3.0, 4.0]


@pytest.mark.parametrize(
    "data, key",
    [
        ({"cont": 1}, "cont: unknown key"),
        ({"inner": {"rat": 1}}, "inner.rat: unknown key"),
        ({"count": 0}, "count: must be >= 1"),
        ({"count": "many"}, "count: expected an integer"),
        ({"count": True}, "count: expected an integer"),
        ({"inner": {"rate": 2.0}}, "inner.rate: must be <= 1.0"),
        ({"inner": {"rate": float("nan")}}, "inner.rate: expected a finite number"),
        ({"inner": {"mode": "c"}}, "inner.mode: 'c' is not one of"),
        ({"pair": [1]}, "pair: expected 2 values"),
        ({"flag": "yes"}, "flag: expected true or false"),
        ({"inner": 3}, "inner: expected a mapping"),
    ],
)
def test_errors_name_the_key(data, key):
    with pytest.raises(ConfigError) as e:
        from_dict(Outer, data)
    msg = str(e.value)
    assert msg.startswith(key)
    assert "\n" not in msg


def test_overrides_are_dotted_and_typed():
    assert parse_override("a.b=3") == (["a", "b"], 3)
    assert parse_override("x=[1, 2]") == (["x"], [1, 2])
    data = apply_overrides({"inner": {"rate": 0.1}}, ["inner.mode=b", "count=7"])
    assert from_dict(Outer, data) == Outer(count=7, inner=Inner(rate=0.1, mode="b"))
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_override("count")


def test_load_yaml_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_yaml(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n")
    with pytest.raises(ConfigError, match="mapping at the top level"):
        load_yaml(lst)
