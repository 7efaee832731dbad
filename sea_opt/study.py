"""Study configs (TOML) and `run_study`: dispatch on `[study] kind`.

Kinds: "design-sweep" (the default when `kind` is absent; sea_opt.sweep, schema in
docs/study-config.md) and "paper-reproduction" (sea_opt.paper).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from pathlib import Path

from .errors import ConfigError, UserError
from .paper import run_paper_study
from .results import StudySummary, config_hash  # noqa: F401  (re-exported)
from .sweep import run_sweep_study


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
    return config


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
        child = node.get(part)
        if not isinstance(child, dict):
            where = ".".join(parts[: i + 1])
            raise ConfigError(f"{path}: --set {key}: no section [{where}] in the config")
        node = child
    node[parts[-1]] = value


def run_study(path: str | os.PathLike, out_dir: str | os.PathLike | None = None,
              overrides: Sequence[str] = (), quiet: bool = False,
              resume: bool = False) -> StudySummary:
    """Run the study at `path`; results replace `out_dir` (default results/<name>) atomically.

    resume: continue a design sweep from its checkpoint (sea_opt.sweep, docs/scaling.md)."""
    p = Path(path)
    config = load_config(p, overrides)
    study = config.get("study")
    if not isinstance(study, dict):
        raise ConfigError(f"{p}: missing section [study]")
    kind = study.get("kind", "design-sweep")
    name = study.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{p}: study.name must be a non-empty string")
    target = Path(out_dir) if out_dir is not None else Path("results") / name
    if resume and kind == "paper-reproduction":
        raise UserError(f"{p}: --resume applies to design-sweep studies; study.kind is {kind!r}")
    if kind == "paper-reproduction":
        return run_paper_study(config, p, target, quiet=quiet)
    if kind == "design-sweep":
        return run_sweep_study(config, p, target, quiet=quiet, resume=resume)
    raise ConfigError(f"{p}: study.kind must be one of 'design-sweep', 'paper-reproduction', "
                      f"got {kind!r}")
