"""Configuration from YAML files and ``key=value`` overrides."""

from pathlib import Path

import pytest

from aeroinspect.config import build_config, load_yaml
from aeroinspect.enhance import METHODS, AFEConfig, CLAHEConfig, NoConfig, get_method
from aeroinspect.errors import ConfigError, InputError


def test_every_spec_method_is_registered() -> None:
    assert set(METHODS) == {"identity", "he", "clahe", "agcwd", "iagcwd", "afe"}
    assert get_method("afe").config_type is AFEConfig


def test_overrides_apply_with_types() -> None:
    cfg = build_config(AFEConfig, overrides=["beta_con=0.5", "ksize=7", " sigma = 1.5"])
    assert cfg == AFEConfig(beta_con=0.5, ksize=7, sigma=1.5)
    assert build_config(CLAHEConfig) == CLAHEConfig()


def test_mapping_then_overrides(tmp_path: Path) -> None:
    (tmp_path / "afe.yaml").write_text("%YAML:1.0\n---\nbeta_con: 1\nksize: 3\n")
    mapping = load_yaml(tmp_path / "afe.yaml")
    assert mapping == {"beta_con": 1, "ksize": 3}
    cfg = build_config(AFEConfig, mapping, ["ksize=9"])
    assert cfg == AFEConfig(beta_con=1.0, ksize=9)
    assert isinstance(cfg.beta_con, float)


@pytest.mark.parametrize(
    ("config", "mapping", "overrides", "match"),
    [
        (AFEConfig, None, ["gamma=2"], "unknown parameter 'gamma'.*alpha"),
        (AFEConfig, None, ["beta_con"], "key=value"),
        (AFEConfig, None, ["=3"], "key=value"),
        (AFEConfig, None, ["beta_con=lots"], "not a valid float"),
        (AFEConfig, None, ["ksize=5.5"], "not a valid int"),
        (AFEConfig, None, ["ksize=6"], "odd"),
        (AFEConfig, {"ksize": 5.0}, [], "not a valid int"),
        (AFEConfig, {"ksize": True}, [], "not a valid int"),
        (AFEConfig, {"sigma": [1]}, [], "not a valid float"),
        (NoConfig, None, ["x=1"], "valid: none"),
    ],
)
def test_bad_values_say_what_is_wrong(config, mapping, overrides, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        build_config(config, mapping, overrides)


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        load_yaml(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_yaml(tmp_path / "list.yaml")
    (tmp_path / "broken.yaml").write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_yaml(tmp_path / "broken.yaml")
    (tmp_path / "empty.yaml").write_text("")
    assert load_yaml(tmp_path / "empty.yaml") == {}
