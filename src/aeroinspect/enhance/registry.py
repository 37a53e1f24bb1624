"""Enhancement methods by name, with their configuration types."""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeroinspect.enhance.afe import AFEConfig, afe
from aeroinspect.enhance.baselines import CLAHEConfig, NoConfig, clahe, he, identity
from aeroinspect.enhance.gamma import AGCWDConfig, IAGCWDConfig, agcwd, iagcwd
from aeroinspect.errors import ConfigError


@dataclass(frozen=True)
class Method:
    """A named enhancer: ``fn(image, config) -> image`` and the type of its config."""

    name: str
    fn: Callable[[np.ndarray, Any], np.ndarray]
    config_type: type
    summary: str


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("identity", identity, NoConfig, "no change (baseline)"),
        Method("he", he, NoConfig, "global histogram equalisation"),
        Method("clahe", clahe, CLAHEConfig, "contrast-limited adaptive HE"),
        Method("agcwd", agcwd, AGCWDConfig, "adaptive gamma with weighting distribution"),
        Method("iagcwd", iagcwd, IAGCWDConfig, "truncated AGCWD, negative image when bright"),
        Method("afe", afe, AFEConfig, "IAGCWD contrast mask + unsharp mask (the thesis')"),
    )
}


def get_method(name: str) -> Method:
    """The method called ``name``; :class:`ConfigError` listing the valid names otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise ConfigError(
            f"unknown enhancement method {name!r}; choose one of: {', '.join(METHODS)}"
        ) from None


def enhance(image: np.ndarray, method: str = "afe", config: Any = None) -> np.ndarray:
    """Enhance ``image`` with the named method (default config when ``config`` is None)."""
    entry = get_method(method)
    return entry.fn(image, entry.config_type() if config is None else config)
