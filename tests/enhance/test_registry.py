"""Method lookup and ``key=value`` parameter overrides."""

import pytest

from aeroinspect.enhance import METHODS, AFEConfig, CLAHEConfig, NoConfig, get_method, parse_params
from aeroinspect.errors import ConfigError


def test_every_spec_method_is_registered() -> None:
    assert set(METHODS) == {"identity", "he", "clahe", "agcwd", "iagcwd", "afe"}
    assert get_method("afe").config_type is AFEConfig


def test_params_override_defaults_with_types() -> None:
    cfg = parse_params(AFEConfig, ["beta_con=0.5", "ksize=7", " sigma=1.5"])
    assert cfg == AFEConfig(beta_con=0.5, ksize=7, sigma=1.5)
    assert parse_params(CLAHEConfig, []) == CLAHEConfig()


@pytest.mark.parametrize(
    ("config", "params", "match"),
    [
        (AFEConfig, ["gamma=2"], "unknown parameter 'gamma'.*alpha"),
        (AFEConfig, ["beta_con"], "key=value"),
        (AFEConfig, ["=3"], "key=value"),
        (AFEConfig, ["beta_con=lots"], "not a valid float"),
        (AFEConfig, ["ksize=5.5"], "not a valid int"),
        (AFEConfig, ["ksize=6"], "odd"),
        (NoConfig, ["x=1"], "valid: none"),
    ],
)
def test_bad_params_say_what_is_wrong(config: type, params: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_params(config, params)
