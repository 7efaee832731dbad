"""Study configs (TOML) and `run_study`: dispatch on `[study] kind`.

Kinds: "design-sweep" (the default when `kind` is absent; sea_opt.sweep, schema in
docs/study-config.md) and "paper-reproduction" (sea_opt.paper).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from pathlib import Path

from . import checkpoint
from .errors import ConfigError, UserError
from .output_paths import (
    check_output_file,
    check_results_folder,
    check_study_name,
    clean_file_leftovers,
    clean_folder_leftovers,
    same_file,
)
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


def _input_files(config: dict, path: Path) -> list[Path]:
    """The study file and every file its config names (keys ending in `_csv`, and
    `parts.plant`, relative to the study file's folder)."""
    found = [path]

    def walk(node):
        for key, value in node.items():
            if isinstance(value, dict):
                walk(value)
            elif (key.endswith("_csv") or key == "plant") and isinstance(value, str) \
                    and value:
                found.append(Path(value) if Path(value).is_absolute() else path.parent / value)

    walk(config)
    return found


def _prepare_target(out: str | os.PathLike, flag: str, inputs: list[Path],
                    create_folder: bool) -> Path:
    """Check the results folder and its checkpoint path before any work (sea_opt.output_paths),
    then repair or remove what a killed run of the same output left behind."""
    target = check_results_folder(out, flag, inputs, create_folder)
    ck = checkpoint.path_for(target)
    check_output_file(ck, f"{flag} {target} (its checkpoint)", create_folder)
    for source in inputs:
        if same_file(ck, source):
            raise UserError(f"{flag} {target}: its checkpoint {ck} would overwrite the input "
                            f"{source}; choose another results folder")
    clean_folder_leftovers(target)
    clean_file_leftovers(ck)
    return check_results_folder(target, flag, inputs, create_folder)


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
    name = check_study_name(study.get("name"), f"{p}: study.name")
    if out_dir is None:  # results/ is made when missing; an --out folder's parent must exist
        target = _prepare_target(Path("results") / name, "study.name", _input_files(config, p),
                                 create_folder=True)
    else:
        target = _prepare_target(out_dir, "--out", _input_files(config, p), create_folder=False)
    if resume and kind == "paper-reproduction":
        raise UserError(f"{p}: --resume applies to design-sweep studies; study.kind is {kind!r}")
    if kind == "paper-reproduction":
        return run_paper_study(config, p, target, quiet=quiet)
    if kind == "design-sweep":
        return run_sweep_study(config, p, target, quiet=quiet, resume=resume)
    raise ConfigError(f"{p}: study.kind must be one of 'design-sweep', 'paper-reproduction', "
                      f"got {kind!r}")
