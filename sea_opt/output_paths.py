"""Where sea-opt may write: one rule for every command's output paths, and atomic replaces.

- A study name is a plain folder name (STUDY_NAME_RULE).
- An output file may be new or replace a regular file; never a folder, a link, a device, an
  input of the same command or another output of it. Its folder must exist and be writable.
- A results folder may be new, an empty folder, or a folder sea-opt wrote itself: one that
  holds the marker file MANIFEST_NAME. Anything else is refused before any work is done.
- A results folder is replaced in one step: the new folder is swapped with the old one by
  renameat2(RENAME_EXCHANGE) (Linux), so the previous results or the new ones are at the path
  at every instant. Where the swap is not available it is two renames; a run killed between
  them is repaired by the next run of the same output, which puts the previous results back.
- Temporary names carry a mark, `.NAME.sea-opt-<host>-<pid>-<token>.tmp` (or `.old`), and a
  temporary folder holds the marker file; leftovers of a process that is gone are removed (or
  put back) by the next write of the same target. Nothing without the mark is touched.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import stat
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from .errors import ConfigError, UserError

STUDY_NAME_RULE = ("1 to 100 characters from A-Z, a-z, 0-9, '-', '_' and '.', starting with a "
                   "letter or digit (a plain folder name)")
_STUDY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")

MANIFEST_NAME = ".sea-opt-results.json"
"""Marker file in every results folder sea-opt writes; only such folders are ever replaced."""

_MANIFEST_MAX_BYTES = 65536

NAME_MAX_BYTES = 200
"""Longest output file or folder name: the temporary name beside it adds about 40 bytes, and
file systems allow 255."""


def is_study_name(name: object) -> bool:
    """True when `name` is a plain folder name (STUDY_NAME_RULE)."""
    return isinstance(name, str) and _STUDY_NAME.fullmatch(name) is not None


def check_study_name(name: object, where: str) -> str:
    """`name` if it is a plain folder name (STUDY_NAME_RULE), else a ConfigError naming
    `where` (e.g. 'study.toml: study.name')."""
    if not is_study_name(name):
        raise ConfigError(f"{where} must be {STUDY_NAME_RULE}; got {name!r}")
    return name


def manifest_text(study: str, kind: str, files: Sequence[str] = ()) -> str:
    """The marker file's content: what wrote the folder and every entry it wrote (relative
    paths, sorted), so the same config gives the same bytes."""
    return json.dumps({"written_by": "sea-opt", "format": 1, "study": study, "kind": kind,
                       "files": sorted(files),
                       "note": "this folder was written by sea-opt; a later run with the same "
                               "output replaces it whole, if it holds nothing but these files"},
                      indent=2, sort_keys=True) + "\n"


def _marker(folder: Path) -> dict | None:
    """The folder's marker (a regular file naming sea-opt and listing its files), or None."""
    marker = folder / MANIFEST_NAME
    try:
        st = os.lstat(marker)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MANIFEST_MAX_BYTES:
            return None
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("written_by") != "sea-opt" \
            or not isinstance(data.get("files"), list):
        return None
    return data


def is_results_folder(path: str | os.PathLike) -> bool:
    """True when `path` is a folder holding sea-opt's marker file (a regular file)."""
    return _marker(Path(path)) is not None


def _listing(folder: Path) -> list[str]:
    """Every entry below `folder` (files, links and folders) as a relative POSIX path, sorted;
    the marker itself left out."""
    found = []
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in (*dirnames, *filenames):
            rel = (Path(dirpath) / name).relative_to(folder).as_posix()
            if rel != MANIFEST_NAME:
                found.append(rel)
    return sorted(found)


def foreign_entries(folder: str | os.PathLike) -> list[str]:
    """Entries of results folder `folder` that its marker does not list (all of them when
    there is no marker): what replacing the folder would lose."""
    folder = Path(folder)
    marker = _marker(folder)
    listed = set(marker["files"]) if marker is not None else set()
    return [e for e in _listing(folder) if e not in listed]


def _show(path: str | os.PathLike) -> str:
    """A path as the person typed it; quoted when empty or holding control characters, so a
    message stays one line."""
    text = os.fspath(path)
    return text if text and text.isprintable() else repr(text)


def _describe(path: str | os.PathLike, flag: str) -> str:
    """How a message names a path: the flag and the path as the person typed it."""
    return f"{flag} {_show(path)}" if flag else _show(path)


def _check_text(path: str | os.PathLike, flag: str) -> Path:
    text = os.fspath(path)
    if text == "":
        raise UserError(f"{flag} '': expected a path")
    if "\x00" in text:
        raise UserError(f"{flag} {text!r}: a path cannot hold a NUL byte")
    return Path(text)


def _check_name_length(path: Path, label: str) -> None:
    if len(os.fsencode(path.name)) > NAME_MAX_BYTES:
        raise UserError(f"{label}: the name is longer than {NAME_MAX_BYTES} bytes; choose a "
                        "shorter one")


def _lstat(path: Path, label: str) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        raise UserError(f"{label}: a folder on this path is a file") from None
    except OSError as exc:
        raise UserError(f"{label}: cannot be used ({exc.strerror})") from None


def _check_folder_for(path: Path, label: str, create: bool) -> None:
    """The folder that will hold `path` exists (or, with `create`, can be made) and is
    writable; else a UserError."""
    parent = path.parent
    probe = parent
    while True:
        st = _lstat(probe, label)
        if st is not None:
            break
        if probe == probe.parent:
            break
        probe = probe.parent
    try:
        is_dir = st is not None and stat.S_ISDIR(os.stat(probe).st_mode)
    except OSError:
        is_dir = False
    if st is not None and not is_dir:
        raise UserError(f"{label}: {_show(probe)} is a file, not a folder")
    if probe != parent and not create:
        raise UserError(f"{label}: output folder {_show(parent)} does not exist")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UserError(f"{label}: folder {_show(probe)} is not writable")


def check_output_file(path: str | os.PathLike, flag: str = "",
                      create_folder: bool = False) -> Path:
    """`path` as a Path if a file may be written there, else a UserError naming `flag`.

    Allowed: a new file in an existing writable folder, or an existing regular file (replaced
    whole). Refused: '', a folder, '.', a name ending in a separator, a symbolic link, a
    device, pipe or socket, a missing (unless `create_folder`) or unwritable folder, a path
    below a file."""
    p = _check_text(path, flag)
    text = os.fspath(path)
    label = _describe(path, flag)
    if text.endswith(("/", os.sep)) or p.name in ("", ".", ".."):
        raise UserError(f"{label}: is a folder name; expected a file name")
    _check_name_length(p, label)
    st = _lstat(p, label)
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise UserError(f"{label}: is a symbolic link; give the path of the "
                            "file itself (sea-opt replaces only regular files)")
        if stat.S_ISDIR(st.st_mode):
            raise UserError(f"{label}: is a folder; expected a file name")
        if not stat.S_ISREG(st.st_mode):
            raise UserError(f"{label}: is not a regular file (a device, pipe or "
                            "socket); sea-opt writes only regular files")
    _check_folder_for(p, label, create=create_folder)
    return p


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when `a` and `b` name the same file (same resolved path, or the same inode)."""
    try:
        return os.path.realpath(a) == os.path.realpath(b) or os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_outputs(outputs: Sequence[tuple[str, str | os.PathLike | None]],
                  inputs: Sequence[tuple[str, str | os.PathLike]] = ()) -> None:
    """Check every output file of one command (flag, path; None = not asked for): each by
    `check_output_file`, no two the same, none the same as an input (flag, path)."""
    given = [(flag, os.fspath(path), check_output_file(path, flag))
             for flag, path in outputs if path is not None]
    for i, (flag, text, path) in enumerate(given):
        for other_flag, other_text, other in given[:i]:
            if same_file(path, other):
                raise UserError(f"{flag} {_show(text)}: same file as {other_flag} "
                                f"{_show(other_text)}; give each output its own path")
        for in_flag, in_path in inputs:
            if same_file(path, in_path):
                raise UserError(f"{flag} {_show(text)}: is the input {_show(in_path)} "
                                f"({in_flag}); an output never overwrites an input: choose "
                                "another path")


def record_in_results_folder(folder: str | os.PathLike, *entries: str) -> None:
    """Add `entries` (paths relative to `folder`) to the marker of results folder `folder`,
    for a command that writes a file into a folder sea-opt wrote (so a later run may still
    replace it). Nothing happens when `folder` is not a marked results folder."""
    folder = Path(folder)
    marker = _marker(folder)
    if marker is None:
        return
    files = sorted({*marker["files"], *(Path(e).as_posix() for e in entries)})
    with atomic_file(folder / MANIFEST_NAME) as tmp:
        tmp.write_text(manifest_text(marker.get("study", folder.name),
                                     marker.get("kind", "results"), files), encoding="utf-8")


def _inside(path: Path, folder: Path) -> bool:
    try:
        p, f = os.path.realpath(path), os.path.realpath(folder)
    except (OSError, ValueError):
        return False
    return p == f or p.startswith(f.rstrip(os.sep) + os.sep)


def check_results_folder(path: str | os.PathLike, flag: str = "--out",
                         inputs: Iterable[str | os.PathLike] = (),
                         create_folder: bool = False) -> Path:
    """`path` as a Path if a results folder may be written there, else a UserError.

    Allowed: a new folder in an existing writable folder (or one that can be made, with
    `create_folder`), an empty folder, or a folder holding sea-opt's marker file. Refused:
    '', '.', '..', a file, a link, a device, a folder holding anything sea-opt did not write,
    the current folder or one above it, a folder holding one of `inputs`."""
    p = _check_text(path, flag)
    label = _describe(path, flag)
    if p.name in ("", ".", ".."):
        raise UserError(f"{label}: give a results folder by name (e.g. "
                        "results/my-study), not '.' or '..'")
    _check_name_length(p, label)
    st = _lstat(p, label)
    if st is None or stat.S_ISDIR(st.st_mode):
        if _inside(Path.cwd(), p):
            raise UserError(f"{label}: holds the current folder; choose a folder "
                            "that does not contain it")
        for source in inputs:
            if _inside(Path(source), p):
                raise UserError(f"{label}: holds the input {_show(source)}; results "
                                "replace the folder whole: choose another folder")
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise UserError(f"{label}: is a symbolic link; give the folder itself")
        if stat.S_ISREG(st.st_mode):
            raise UserError(f"{label}: is a file; results go to a folder: give a "
                            "new folder name")
        if not stat.S_ISDIR(st.st_mode):
            raise UserError(f"{label}: is not a folder (a device, pipe or socket)")
        _readable(p, label)
        if not is_results_folder(p) and _listing(p):
            raise UserError(
                f"{label}: folder holds files sea-opt did not write (it has no "
                f"{MANIFEST_NAME} marker) and would be replaced whole; give a new or empty "
                "folder, or move those files away first")
        foreign = foreign_entries(p)
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise UserError(
                f"{label}: sea-opt wrote this folder but not {foreign[0]!r}{more} in it, and "
                "the folder would be replaced whole; move what you added away first, or give "
                "another folder")
    _check_folder_for(p, label, create=create_folder)
    return p


def _readable(folder: Path, label: str) -> None:
    try:
        with os.scandir(folder):
            pass
    except OSError as exc:
        raise UserError(f"{label}: cannot be read ({exc.strerror})") from None


# ---- marked temporary names and the cleanup of leftovers ----------------------------------

_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def _temp_name(target: Path, suffix: str) -> Path:
    token = secrets.token_hex(4)
    return target.parent / f".{target.name}.sea-opt-{_HOST}-{os.getpid()}-{token}.{suffix}"


def _leftovers(target: Path, suffix: str) -> list[Path]:
    """Marked temporaries of `target` left by processes of this host that are gone."""
    pattern = re.compile(re.escape(f".{target.name}.sea-opt-{_HOST}-") +
                         r"(\d+)-[0-9a-f]{8}\." + re.escape(suffix))
    found = []
    try:
        entries = os.listdir(target.parent if str(target.parent) else ".")
    except OSError:
        return []
    for entry in sorted(entries):
        m = pattern.fullmatch(entry)
        if m and not _alive(int(m.group(1))):
            found.append(target.parent / entry)
    return found


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def clean_file_leftovers(target: str | os.PathLike) -> None:
    """Remove marked temporary files of `target` whose writer is gone (regular files only)."""
    for p in _leftovers(Path(target), "tmp"):
        with contextlib.suppress(OSError):
            if stat.S_ISREG(os.lstat(p).st_mode):
                p.unlink()


def clean_folder_leftovers(target: str | os.PathLike) -> None:
    """Repair and tidy after a killed run writing results folder `target`: if `target` is
    missing and a marked previous-results folder (`.old`) is left, put it back; remove the
    other marked temporary folders that hold the marker file (or nothing)."""
    target = Path(target)
    olds = [p for p in _leftovers(target, "old") if _ours(p)]
    if olds and _lstat(target, str(target)) is None:
        os.rename(olds.pop(), target)  # the previous results return to their path
    for p in [*olds, *(p for p in _leftovers(target, "tmp") if _ours(p))]:
        remove_marked(p)


def remove_marked(folder: Path) -> None:
    """Remove a folder sea-opt marked, its marker last: a removal cut short leaves a folder
    that is still marked, so a later run finishes it."""
    with contextlib.suppress(OSError):
        with os.scandir(folder) as it:
            entries = [e for e in it if e.name != MANIFEST_NAME]
        for e in entries:
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.unlink(e.path)
    with contextlib.suppress(OSError):
        os.unlink(folder / MANIFEST_NAME)
    with contextlib.suppress(OSError):
        os.rmdir(folder)


def _ours(folder: Path) -> bool:
    try:
        if not stat.S_ISDIR(os.lstat(folder).st_mode):
            return False
        return is_results_folder(folder) or not any(os.scandir(folder))
    except OSError:
        return False


# ---- atomic writes --------------------------------------------------------------------------

@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, flag: str = "") -> Iterator[Path]:
    """Yield a marked temporary path beside `path`; on success it replaces `path`, on error it
    goes. `path` must pass `check_output_file` (checked here too)."""
    target = check_output_file(path, flag)
    clean_file_leftovers(target)
    tmp = _temp_name(target, "tmp")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        check_output_file(target, flag)  # still a regular file (or absent) at the rename
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, study: str | None = None,
                     kind: str = "results", flag: str = "--out") -> Iterator[Path]:
    """Yield a fresh marked folder beside `path`; on success it replaces `path` whole.

    `path` must pass `check_results_folder` (checked on entry and again at the swap).
    The folder is marked as sea-opt's (MANIFEST_NAME, `manifest_text` with `study`, default
    the folder's name, and `kind`), and the marker lists what it holds at the end. On error
    the temporary folder is removed and whatever was at `path` is left untouched."""
    target = check_results_folder(path, flag, create_folder=True)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_folder_leftovers(target)
    tmp = _temp_name(target, "tmp")
    tmp.mkdir(mode=0o700)
    try:
        study = study if study is not None else target.name
        (tmp / MANIFEST_NAME).write_text(manifest_text(study, kind), encoding="utf-8")
        yield tmp
        (tmp / MANIFEST_NAME).write_text(manifest_text(study, kind, _listing(tmp)),
                                         encoding="utf-8")
        os.chmod(tmp, 0o755)
        previous = _install(tmp, target, flag)
    except BaseException:
        remove_marked(tmp)
        raise
    if previous is not None:
        remove_marked(previous)


def _install(new: Path, target: Path, flag: str) -> Path | None:
    """Put folder `new` at `target`; returns where the previous results now are (to remove),
    or None when there were none."""
    check_results_folder(target, flag, create_folder=True)  # nothing foreign appeared since
    if _lstat(target, _describe(target, flag)) is None:
        os.rename(new, target)
        return None
    if exchange(new, target):
        return new  # one step: `new` now holds the previous results
    old = _temp_name(target, "old")
    os.rename(target, old)
    try:
        _between_renames()
        os.rename(new, target)
    except BaseException:
        os.rename(old, target)  # an error in the window: the previous results go back
        raise
    return old


def _between_renames() -> None:
    """The two-rename fallback's window (a hook for fault-injection tests)."""


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _renameat2():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap paths `a` and `b` in one atomic step (Linux renameat2 RENAME_EXCHANGE). False
    where the system or file system does not offer it (nothing was changed then)."""
    fn = _renameat2()
    if fn is None:
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))
