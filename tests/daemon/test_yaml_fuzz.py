"""Property tests of the YAML loader every configuration, scenario and map goes
through (:func:`manetd.yamlconf.parse_yaml`) and of building a robot configuration
from what it returns: data or a :class:`ConfigError`, fast, never anything else.
Fixed seed (``derandomize``): the same examples on every run."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manetd.daemon.config import DaemonConfig
from manetd.yamlconf import ConfigError, build, parse_yaml

ROBOT = (Path(__file__).resolve().parents[2] / "configs" / "robot.yaml").read_text()
SLOW_S = 2.0
"""One example's budget (s): a bounded parse of a short text takes milliseconds."""

FUZZ = settings(derandomize=True, max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])

# pieces of YAML syntax, so that random joins reach the parser's and composer's corners
TOKENS = ["a", "id", ":", ": ", "- ", "[", "]", "{", "}", ",", "&x ", "*x", "&y ", "*y", "<<: ",
          "!!int ", "!!float ", "!!bool ", "!!str ", "!!timestamp ", "!!binary ", "!!set ", "!!map ",
          "!!seq ", "!!null ", "!!python/object ", "!custom ", "? ", "|", ">", "'", '"', "#",
          "\n", "\n  ", "\n    ", "---\n", "...\n", "%YAML 1.1\n", "%TAG ! tag:x,2000:\n", "1", "0x1F",
          "0o17", "1:20", "1.0e12", "1e400", "-.inf", ".nan", "010", "1" + "0" * 80, "yes", "~",
          "2024-01-01", "\t", "\\", "\x00", "\ufeff", "é", "\u2028"]


def _parse(text: str) -> Any:
    t0 = time.perf_counter()
    try:
        return parse_yaml(text, "fuzz.yaml")
    except ConfigError as exc:
        assert exc.source == "fuzz.yaml" and len(str(exc)) < 2000
        return exc
    finally:
        assert time.perf_counter() - t0 < SLOW_S


@FUZZ
@given(st.lists(st.sampled_from(TOKENS), max_size=60).map("".join))
def test_yaml_fragments_give_data_or_config_error(text: str) -> None:
    _parse(text)


@FUZZ
@given(st.text(max_size=300))
def test_any_text_gives_data_or_config_error(text: str) -> None:
    _parse(text)


@FUZZ
@given(levels=st.integers(1, 12), width=st.integers(1, 12))
def test_alias_expansion_is_refused_past_the_bound_and_kept_below(levels: int, width: int) -> None:
    lines = ["a0: &a0 [x]"] + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]"
                               for i in range(1, levels + 1)]
    got = _parse("\n".join(lines))
    expanded = sum(width**i for i in range(levels + 1))  # nodes of the last anchor alone
    if width**levels > 20_000:
        assert isinstance(got, ConfigError)
        assert "aliases expand" in got.problem or "nested deeper" in got.problem
    elif expanded < 2_000:
        assert isinstance(got, dict) and len(got) == levels + 1


@st.composite
def _mutated_robot(draw: st.DrawFn) -> Any:
    """robot.yaml's data with one key set to a hostile value."""
    data = yaml.safe_load(ROBOT)
    node = data
    for _ in range(draw(st.integers(0, 3))):
        keys = list(node) if isinstance(node, dict) else []
        if not keys:
            break
        k = draw(st.sampled_from(sorted(keys)))
        if not isinstance(node[k], dict):
            break
        node = node[k]
    hostile = st.one_of(
        st.none(), st.booleans(), st.integers(), st.integers(10**300, 10**400),
        st.just(10**5000), st.floats(), st.text(max_size=50), st.just("x" * 100_000),
        st.lists(st.integers(), max_size=5), st.dictionaries(st.text(max_size=5), st.integers(),
                                                             max_size=3),
        st.recursive(st.integers(), lambda s: st.lists(s, max_size=3), max_leaves=20))
    key = draw(st.sampled_from(sorted(node)) | st.text(max_size=8))
    node[key] = draw(hostile)
    return data


@FUZZ
@given(_mutated_robot())
def test_hostile_values_give_a_config_or_config_error(data: Any) -> None:
    t0 = time.perf_counter()
    try:
        cfg = build(DaemonConfig, data, "fuzz.yaml")
    except ConfigError as exc:
        assert len(str(exc)) < 2000
    else:
        cfg.validate()
    assert time.perf_counter() - t0 < SLOW_S
