"""Checkpoints of a long design sweep: its running state in one file, replaced atomically.

A checkpoint is a NumPy `.npz` archive beside the results folder, `<out>.checkpoint.npz`
(results/robinson1999 → results/robinson1999.checkpoint.npz). It holds a JSON header (format,
the key it was written for, the next chunk start and the scalar counters) and the state
arrays (counts per constraint, the running Pareto front and its buffer, the plot sample,
the feasible indices when they are being collected). It is written to a temporary file,
flushed to disk and renamed over the previous one, so a process killed at any moment leaves
either the previous checkpoint or the new one, never a torn file.

The key is a SHA-256 over everything that decides the sweep's output: the resolved config
(less the checkpoint interval itself), the design space's hash, the candidate count, the
constraint and objective names, the float width and the sea-opt version. A checkpoint
whose key differs is never used (`load` raises UserError saying so).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from .errors import UserError
from .io import atomic_file

FORMAT = 2
"""Checkpoint layout version (part of the key)."""

META = "_meta"


def path_for(out_dir: str | os.PathLike) -> Path:
    """Where the checkpoint of a run writing `out_dir` lives: `<out_dir>.checkpoint.npz`."""
    out = Path(out_dir)
    return out.parent / f"{out.name}.checkpoint.npz"


def key(parts: dict) -> str:
    """SHA-256 of `parts` (JSON-able) in canonical JSON, with the checkpoint format."""
    blob = json.dumps({"checkpoint_format": FORMAT, **parts}, sort_keys=True,
                      separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def save(path: Path, key_: str, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write the checkpoint atomically (temporary file, fsync, rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = json.dumps({"format": FORMAT, "key": key_, **meta}, sort_keys=True)
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **{META: np.frombuffer(header.encode(), dtype=np.uint8)}, **arrays)
        fh.flush()
        os.fsync(fh.fileno())


def read_meta(path: Path) -> dict:
    """The JSON header of a checkpoint; UserError naming the file if it cannot be read."""
    return _read(path, header_only=True)[0]


def load(path: Path, key_: str) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, arrays) of the checkpoint at `path`, which must have been written for `key_`."""
    meta, arrays = _read(path, header_only=False)
    if meta.get("format") != FORMAT or meta.get("key") != key_:
        raise UserError(
            f"{path}: this checkpoint was written for a different config or design space "
            f"(checkpoint key {str(meta.get('key'))[:12]}..., this run {key_[:12]}...); "
            "run without --resume to start over (it is then replaced), or delete it")
    return meta, arrays


def _read(path: Path, header_only: bool) -> tuple[dict, dict[str, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z[META]).decode())
            arrays = {} if header_only else {k: z[k] for k in z.files if k != META}
    except OSError as exc:
        raise UserError(f"{path}: cannot read the checkpoint ({exc.strerror or exc}); delete "
                        "it to start over") from None
    except KeyError:
        raise UserError(f"{path}: not a sea-opt checkpoint (an .npz archive without a sea-opt "
                        "header); delete it to start over") from None
    except (ValueError, EOFError, zipfile.BadZipFile, UnicodeDecodeError):
        raise UserError(f"{path}: not a sea-opt checkpoint (not a readable .npz archive); "
                        "delete it to start over") from None
    if not isinstance(meta, dict):
        raise UserError(f"{path}: not a sea-opt checkpoint (no header); delete it to start over")
    return meta, arrays
