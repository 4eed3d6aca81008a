"""Safe config loading: malformed text, unknown keys and bad values name file and key path."""

import pytest

from myomesh.configio import Section, load_mapping
from myomesh.errors import ConfigError


def test_yaml_tags_are_refused(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("x: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ConfigError, match="c.yaml: malformed YAML"):
        load_mapping(p)


def test_malformed_yaml_gives_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("a: 1\nb: [1, 2\n")
    with pytest.raises(ConfigError, match=r"c.yaml: malformed YAML at line \d"):
        load_mapping(p)


def test_key_paths_in_messages(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("steps:\n  - dt: -1\n  - dt: 0.1\n    typo: 3\n")
    root = Section.load(p)
    steps = root.list("steps")
    with pytest.raises(ConfigError, match=r"c.yaml: steps\[0\].dt: must be > 0"):
        steps[0].number("dt", positive=True)
    steps[1].number("dt", positive=True)
    with pytest.raises(ConfigError, match=r"steps\[1\].typo: unknown key"):
        steps[1].done()
    root.done()


@pytest.mark.parametrize("name,text", [("c.yaml", "dt: 1\ndt: 2\n"),
                                       ("c.json", '{"dt": 1, "dt": 2}')])
def test_duplicate_keys_are_refused(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ConfigError, match=f"{name}: malformed .*duplicate key 'dt'"):
        load_mapping(p)


# -- hostile YAML: each a one-line ConfigError naming the file, never a traceback or a hang --

def _load(tmp_path, text: str):
    path = tmp_path / "hostile.yaml"
    path.write_text(text)
    return path, load_mapping(path)


def test_a_complex_mapping_key_is_an_error_naming_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"hostile\.yaml: .*line 1: a mapping key must be a "
                                          r"plain name or number, found a sequence"):
        _load(tmp_path, "? [a, b]\n: 1\n")


def test_alias_expansion_is_bounded(tmp_path):
    """Six levels of ten aliases each expand to 10^6 nodes ("billion laughs"): refused when
    the document is read, in time linear in its text (each distinct node counted once)."""
    levels = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 6)]
    with pytest.raises(ConfigError, match="expands to more than 100,000 nodes"):
        _load(tmp_path, "\n".join(levels) + "\n")
    with pytest.raises(ConfigError, match="recursive alias"):
        _load(tmp_path, "a: &a [1, *a]\n")
    _, data = _load(tmp_path, "base: &b {E: 1, nu: 0.3}\nmaterial: *b\n")   # plain reuse is fine
    assert data["material"] == {"E": 1, "nu": 0.3}


def test_deep_nesting_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="hostile.yaml: nested too deeply"):
        _load(tmp_path, "a: " + "[" * 5000 + "]" * 5000 + "\n")


def test_yaml_1_2_floats_are_numbers(tmp_path):
    """PyYAML's YAML 1.1 rule reads 1e-9 as a string (no dot, no exponent sign); YAML 1.2
    and every other reader take it as the number. Quoted, it stays a string."""
    _, data = _load(tmp_path, "dt: 1e-9\nbig: 1E5\nx: 2.5e3\ny: -3e+2\ntext: '1e-9'\n"
                              "count: 12\nversion: 1.0\n")
    assert data == {"dt": 1e-9, "big": 1e5, "x": 2500.0, "y": -300.0, "text": "1e-9",
                    "count": 12, "version": 1.0}
    assert isinstance(data["count"], int)
