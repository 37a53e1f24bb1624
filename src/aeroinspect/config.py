"""Configuration: frozen dataclasses with documented defaults, from YAML and ``key=value``.

Every part of the toolkit describes its settings as a frozen dataclass whose defaults are
the thesis' numbers. :func:`build_config` makes one from a YAML mapping and command-line
overrides, checking names and types; :func:`load_yaml` reads a settings file, including
OpenCV-style files that start with a ``%YAML:1.0`` directive (which PyYAML rejects).
"""

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import yaml

from aeroinspect.errors import ConfigError, InputError, read_text


def _node(node: cv2.FileNode) -> Any:
    if node.isMap():
        if node.getNode("dt").isString() and node.getNode("data").isSeq():
            return node.mat().tolist()  # !!opencv-matrix
        return {key: _node(node.getNode(key)) for key in node.keys()}  # noqa: SIM118
    if node.isSeq():
        return [_node(node.at(i)) for i in range(node.size())]
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return node.real()
    if node.isString():
        return node.string()
    return None


def _load_opencv_yaml(path: Path) -> dict[str, Any]:
    """OpenCV-style YAML (``%YAML:1.0``; ``key:value`` without a space, ``!!opencv-matrix``),
    read by OpenCV itself, as ORB-SLAM and EuRoC settings files need."""
    storage = None
    try:  # OpenCV's parse errors can surface as SystemError, opening or reading
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        if not storage.isOpened():
            raise ConfigError(f"{path}: OpenCV cannot read this YAML file")
        root = storage.root()
        if not root.isMap():
            raise ConfigError(f"{path}: expected a mapping of settings")
        return {key: _node(root.getNode(key)) for key in root.keys()}  # noqa: SIM118
    except (cv2.error, SystemError) as exc:
        raise ConfigError(
            f"{path}: not valid OpenCV YAML ({' '.join(str(exc).split())[:120]})"
        ) from None
    finally:
        if storage is not None:
            storage.release()


def load_yaml(path: Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file; :class:`InputError` / :class:`ConfigError`.

    Files starting with ``%YAML:1.0`` are OpenCV's dialect and are read by OpenCV."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    text = read_text(path)
    if text.startswith("%YAML:1.0") or text.startswith("%YAML 1.0"):
        return _load_opencv_yaml(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of settings, got {type(data).__name__}")
    return data


def _coerce(kind: type, key: str, value: object) -> object:
    if isinstance(value, str):
        try:
            return int(value, 10) if kind is int else kind(value)
        except ValueError:
            raise ConfigError(f"parameter {key}={value!r} is not a valid {kind.__name__}") from None
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, kind) and not (kind is int and isinstance(value, bool)):
        return value
    raise ConfigError(f"parameter {key}={value!r} is not a valid {kind.__name__}")


def build_config(
    config_type: type,
    mapping: Mapping[str, object] | None = None,
    overrides: Sequence[str] = (),
    where: str | None = None,
) -> Any:
    """``config_type`` from its defaults, then ``mapping`` (e.g. a YAML file, which
    ``where`` names in the errors its settings cause), then ``key=value`` ``overrides``;
    unknown keys and ill-typed or out-of-range values raise :class:`ConfigError`."""
    fields = {f.name: f.type for f in dataclasses.fields(config_type)}
    prefix = f"{where}: " if where else ""
    items = [(key, value, prefix) for key, value in (mapping or {}).items()]
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"parameter {item!r} is not of the form key=value")
        items.append((key.strip(), raw.strip(), ""))
    values: dict[str, object] = {}
    for key, value, source in items:
        if key not in fields:
            valid = ", ".join(fields) or "none"
            raise ConfigError(
                f"{source}unknown parameter {key!r} for {config_type.__name__}; valid: {valid}"
            )
        try:
            values[key] = _coerce(fields[key], key, value)
        except ConfigError as exc:
            raise ConfigError(f"{source}{exc}") from None
    try:
        return config_type(**values)
    except (ConfigError, TypeError, ValueError) as exc:  # a value its checks refuse
        raise ConfigError(f"{prefix if mapping else ''}{exc}") from None
