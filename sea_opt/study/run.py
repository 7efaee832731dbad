"""`run_study`: read a study config and dispatch on `[study] kind`.

Kinds: "design-sweep" (the default when `kind` is absent; sea_opt.study.pipeline, schema in
docs/study-config.md) and "paper-reproduction" (sea_opt.study.paper).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from .. import checkpoint
from ..errors import ConfigError, UserError
from ..output_paths import (
    check_output_file,
    check_results_folder,
    check_study_name,
    clean_file_leftovers,
    clean_folder_leftovers,
    same_file,
)
from ..results import StudySummary
from .config import load_config
from .paper import run_paper_study
from .pipeline import run_sweep_study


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
