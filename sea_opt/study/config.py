"""Study config files: TOML read, `--set section.key=value` overrides applied, numbers no
float can hold refused (every value then checked against its kind's schema)."""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from pathlib import Path

from ..errors import ConfigError, UserError


def load_config(path: str | os.PathLike, overrides: Sequence[str] = ()) -> dict:
    """Read a TOML study config and apply `section.key=value` overrides (values parsed as TOML)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{p}: no such study file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read study file ({exc})") from None
    try:
        config = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    for item in overrides:
        apply_override(config, item, p)
    reject_unrepresentable_numbers(config, p)
    return config


def reject_unrepresentable_numbers(data, path: str | os.PathLike, where: str = "") -> None:
    """ConfigError naming the key of any TOML integer too large for a float (TOML integers
    are unbounded; every sea-opt number is a float or fits one)."""
    if isinstance(data, dict):
        for k, v in data.items():
            reject_unrepresentable_numbers(v, path, f"{where}.{k}" if where else str(k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            reject_unrepresentable_numbers(v, path, f"{where}[{i}]")
    elif isinstance(data, int) and not isinstance(data, bool):
        try:
            float(data)
        except OverflowError:
            digits = int(data.bit_length() * 0.30103) + 1
            raise ConfigError(f"{path}: {where} is an integer of about {digits} digits, too "
                              f"large for any number sea-opt takes (at most about "
                              f"1.8e308)") from None


def apply_override(config: dict, item: str, path: Path) -> None:
    """Set config[section]...[key] from 'section.key=value'; the value is parsed as TOML."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    parts = key.strip().split(".")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word is a string
    node = config
    for i, part in enumerate(parts[:-1]):
        # A section the file omits is created: the schema check then accepts a documented
        # key in it (`--set outputs.plots=false`) and names an unknown one.
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            where = ".".join(parts[: i + 1])
            raise ConfigError(f"{path}: --set {key}: {where} is a value, not a section")
        node = child
    node[parts[-1]] = value
