"""Output paths: nothing sea-opt did not write is ever replaced, moved or deleted.

Each class of bad output path is refused with exit status 2 before any work, the message names
the key, flag or path, and every file that existed before is byte-identical afterwards.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from sea_opt import output_paths
from sea_opt.cli import main
from sea_opt.output_paths import MANIFEST_NAME

from .test_study_config import BASE

ROOT = Path(__file__).resolve().parent.parent

TINY = BASE.replace("k_s_count = 8", "k_s_count = 3")
"""1 motor x 2 leads x 3 k_s x 2 gain targets = 12 candidates, plots off: about a second."""

EVALUATE_FLAGS = ["--force-required", "750", "--stiction-force", "50",
                  "--impedance-band-hz", "5"]
CANDIDATES = "m_m,b_m,k_s,K_p,K_d,F_sat,V_sat\n128,635,315000,9,0.002,1350,0.25\n"
SIMULATE = ["--m-m-kg", "128", "--b-m-N-s-per-m", "635", "--k-s-N-per-m", "315000",
            "--F-sat-N", "1350", "--V-sat-m-per-s", "0.25", "--K-p", "9", "--K-d-s", "0.002",
            "--duration-s", "0.05"]


def snapshot(root: Path) -> dict[str, object]:
    """Every entry below `root` (hidden ones too): file bytes, 'dir', or its file type."""
    out: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root)] = "dir"
        for name in filenames:
            p = Path(dirpath) / name
            key = os.path.relpath(p, root)
            if p.is_symlink():
                out[key] = ("link", os.readlink(p))
            elif p.is_file():
                out[key] = p.read_bytes()
            else:
                out[key] = ("special", os.lstat(p).st_mode)
    return out


def results(folder: Path) -> dict[str, object]:
    """A results folder's bytes, less summary.json (it holds timings) but with its counts."""
    import json

    out = snapshot(folder)
    summary = json.loads(out.pop("summary.json"))
    out["candidates"] = summary["candidates"]
    return out


def refused(argv: list[str], capsys, root: Path, *needles: str) -> str:
    """Run the CLI; assert exit 2, one line without a traceback naming every needle, and no
    change below `root`."""
    before = snapshot(root)
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)
    assert snapshot(root) == before
    return err


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    """A working folder with a study file and another study's results beside it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study.toml").write_text(TINY)
    other = tmp_path / "results" / "other-study"
    other.mkdir(parents=True)
    (other / "pareto.csv").write_text("kept\n")
    (tmp_path / "notes.txt").write_text("a user's file\n")
    return tmp_path


@pytest.mark.parametrize("name", [".", "..", "/abs/olute", "a/b", "../../x", "a\\u0000b", "",
                                  ".hidden", "x y"])
def test_traversal_study_name_refused(workspace, capsys, name):
    refused(["run", "study.toml", "--set", f'study.name="{name}"', "--quiet"], capsys,
            workspace, "study.name", "study.toml")
    text = TINY.replace('name = "tiny"', f'name = "{name}"')
    (workspace / "named.toml").write_text(text)
    refused(["run", "named.toml", "--quiet"], capsys, workspace, "study.name", "named.toml")


def test_traversal_plain_names_pass():
    for name in ("robinson1999", "biped-knee", "v1.2_final", "A"):
        assert output_paths.check_study_name(name, "study.name") == name


def test_foreign_folder_refused(workspace, capsys):
    thesis = workspace / "thesis"
    thesis.mkdir()
    (thesis / "chapter1.tex").write_text("irreplaceable\n")
    refused(["run", "study.toml", "--out", "thesis", "--quiet"], capsys, workspace,
            "--out thesis", MANIFEST_NAME)
    # the study file's own folder, the current folder, and a folder above it
    for out in (str(workspace), ".", "..", "results"):
        refused(["run", "study.toml", "--out", out, "--quiet"], capsys, workspace, "--out")


def test_foreign_file_inside_a_results_folder_refused(workspace, capsys):
    assert main(["run", "study.toml", "--out", "mine", "--quiet"]) == 0
    (workspace / "mine" / "my-analysis.ipynb").write_text("a user's notebook\n")
    refused(["run", "study.toml", "--out", "mine", "--quiet"], capsys, workspace,
            "--out mine", "my-analysis.ipynb")


def test_own_results_folder_is_replaced_and_marked(workspace, capsys):
    assert main(["run", "study.toml", "--out", "mine", "--quiet"]) == 0
    assert output_paths.is_results_folder(workspace / "mine")
    first = results(workspace / "mine")
    assert main(["run", "study.toml", "--out", "mine", "--quiet"]) == 0
    assert results(workspace / "mine") == first  # same config, same bytes, marker included
    names = sorted(p.name for p in workspace.iterdir())
    assert names == ["mine", "notes.txt", "results", "study.toml"]  # nothing left beside it


def test_file_as_out_refused(workspace, capsys):
    for out in ("study.toml", "notes.txt"):
        refused(["run", "study.toml", "--out", out, "--quiet"], capsys, workspace,
                f"--out {out}", "is a file")
    (workspace / "c.csv").write_text(CANDIDATES)
    for out, needle in (("results", "is a folder"), ("", "--out ''"), (".", "folder name"),
                        ("sub/", "folder name"), ("missing/m.csv", "does not exist"),
                        ("notes.txt/m.csv", "is a file")):
        refused(["evaluate", "c.csv", "--out", out, *EVALUATE_FLAGS], capsys, workspace,
                needle)
    refused(["run", "study.toml", "--out", "nowhere/out", "--quiet"], capsys, workspace,
            "--out nowhere/out", "does not exist")


def test_unwritable_folder_refused(workspace, capsys, monkeypatch):
    locked = workspace / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.geteuid() == 0:  # root writes anywhere: let access() answer as for another user
        real = os.access
        monkeypatch.setattr(output_paths.os, "access", lambda p, mode: real(p, mode) and
                            Path(p).resolve() != locked.resolve())
    try:
        refused(["simulate", *SIMULATE, "--out", "locked/t.csv"], capsys, workspace,
                "--out locked/t.csv", "not writable")
        refused(["run", "study.toml", "--out", "locked/out", "--quiet"], capsys, workspace,
                "--out locked/out", "not writable")
    finally:
        locked.chmod(0o700)


def test_input_as_output_refused(workspace, capsys):
    (workspace / "c.csv").write_text(CANDIDATES)
    refused(["evaluate", "c.csv", "--out", "./c.csv", *EVALUATE_FLAGS], capsys, workspace,
            "--out ./c.csv", "input")
    os.link(workspace / "c.csv", workspace / "hardlink.csv")  # the same file by another name
    refused(["evaluate", "c.csv", "--out", "hardlink.csv", *EVALUATE_FLAGS], capsys,
            workspace, "--out hardlink.csv", "input")
    (workspace / "cmd.csv").write_text("t,F_d\n0,0\n0.01,100\n0.05,100\n")
    refused(["simulate", *SIMULATE, "--scenario", "recorded", "--trajectory", "cmd.csv",
             "--out", "cmd.csv"], capsys, workspace, "--out cmd.csv", "--trajectory")
    (workspace / "log.csv").write_text("t,F_m_cmd,F_l\n0,0,0\n0.002,1,0.5\n")
    refused(["fit", "log.csv", "--k-s-N-per-m", "2e4", "--out", "log.csv"], capsys, workspace,
            "--out log.csv", "input")
    refused(["fit", "log.csv", "--k-s-N-per-m", "2e4", "--plant-out", "log.csv"], capsys,
            workspace, "--plant-out log.csv")
    # a results folder holding a study input, and a checkpoint path that is an input
    own = workspace / "own"
    own.mkdir()
    (own / MANIFEST_NAME).write_text(output_paths.manifest_text("tiny", "design-sweep",
                                                                ["study.toml"]))
    (own / "study.toml").write_text(TINY)
    refused(["run", "own/study.toml", "--out", "own", "--quiet"], capsys, workspace,
            "--out own", "input")
    (workspace / "x.checkpoint.npz").write_text(TINY)
    refused(["run", "x.checkpoint.npz", "--out", "x", "--quiet"], capsys, workspace,
            "checkpoint", "input")


def test_duplicate_outputs_refused(workspace, capsys):
    refused(["simulate", *SIMULATE, "--out", "t.png", "--plot", "t.png"], capsys, workspace,
            "--plot t.png", "--out t.png")
    (workspace / "log.csv").write_text("t,F_m_cmd,F_l\n0,0,0\n0.002,1,0.5\n")
    refused(["fit", "log.csv", "--k-s-N-per-m", "2e4", "--out", "x", "--plant-out", "./x"],
            capsys, workspace, "--plant-out ./x", "--out x")


def test_non_regular_targets_refused(workspace, capsys):
    os.mkfifo(workspace / "pipe")
    (workspace / "c.csv").write_text(CANDIDATES)
    os.symlink("notes.txt", workspace / "link.csv")
    refused(["evaluate", "c.csv", "--out", "pipe", *EVALUATE_FLAGS], capsys, workspace,
            "--out pipe", "not a regular file")
    refused(["evaluate", "c.csv", "--out", "link.csv", *EVALUATE_FLAGS], capsys, workspace,
            "--out link.csv", "symbolic link")
    refused(["run", "study.toml", "--out", "pipe", "--quiet"], capsys, workspace,
            "--out pipe", "not a folder")
    refused(["simulate", *SIMULATE, "--out", "t.csv", "--plot", "/dev/null"], capsys,
            workspace, "--plot /dev/null", "not a regular file")
    assert (workspace / "pipe").is_fifo() and Path("/dev/null").is_char_device()


# ---- kills at the swap point ----------------------------------------------------------------

KILLED_RUN = textwrap.dedent("""\
    import os, signal, sys
    from sea_opt import output_paths
    from sea_opt.cli import main

    def die(*args):
        os.kill(os.getpid(), signal.SIGKILL)

    if sys.argv[1] == "between-renames":   # the two-rename fallback, killed in its window
        output_paths.exchange = lambda a, b: False
        output_paths._between_renames = die
    else:                                  # the one-step swap, killed right after it
        swap = output_paths.exchange
        output_paths.exchange = lambda a, b: swap(a, b) and die()
    main(["run", "study.toml", "--out", "out", "--quiet", "--set", "spring.k_s_count=4"])
    """)


def killed_run(workspace: Path, where: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", KILLED_RUN, where], cwd=workspace, env=env,
                          capture_output=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()


def leftovers(workspace: Path) -> list[str]:
    return sorted(p.name for p in workspace.iterdir() if p.name.startswith(".out."))


@pytest.mark.skipif(output_paths._renameat2() is None, reason="no renameat2 on this system")
def test_kill_right_after_the_swap_leaves_new_results_and_a_cleaned_leftover(workspace):
    assert main(["run", "study.toml", "--out", "out", "--quiet"]) == 0
    old = snapshot(workspace / "out")
    assert main(["run", "study.toml", "--out", "ref", "--quiet",
                 "--set", "spring.k_s_count=4"]) == 0
    new = results(workspace / "ref")
    assert new["candidates"] == 16 and old != snapshot(workspace / "ref")
    killed_run(workspace, "after-swap")
    assert results(workspace / "out") == new  # the new results, whole, at the path
    (left,) = leftovers(workspace)  # the previous results, in a marked temporary folder
    assert snapshot(workspace / left) == old
    assert main(["run", "study.toml", "--out", "out", "--quiet"]) == 0
    assert results(workspace / "out")["candidates"] == 12 and leftovers(workspace) == []


def test_kill_between_the_two_renames_is_repaired_by_the_next_run(workspace):
    assert main(["run", "study.toml", "--out", "out", "--quiet"]) == 0
    old = snapshot(workspace / "out")
    killed_run(workspace, "between-renames")
    assert not (workspace / "out").exists()  # the fallback's window: the path is empty...
    assert sorted(n.rsplit(".", 1)[1] for n in leftovers(workspace)) == ["old", "tmp"]
    output_paths.clean_folder_leftovers(workspace / "out")
    assert snapshot(workspace / "out") == old  # ...and the next run puts the old ones back
    assert leftovers(workspace) == []


def test_leftover_temporary_files_cleaned_only_when_marked(workspace):
    """A killed checkpoint write leaves a marked `.tmp` file: the next write of that target
    removes it; a look-alike without the mark, or of a live process, is kept."""
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    host = output_paths._HOST
    target = workspace / "x.checkpoint.npz"
    stale = workspace / f".x.checkpoint.npz.sea-opt-{host}-{dead}-0123abcd.tmp"
    live = workspace / f".x.checkpoint.npz.sea-opt-{host}-{os.getpid()}-0123abcd.tmp"
    foreign = workspace / ".x.checkpoint.npz.0123abcd.tmp"
    for p in (stale, live, foreign):
        p.write_text("partial")
    with output_paths.atomic_file(target) as tmp:
        tmp.write_text("complete")
    assert target.read_text() == "complete"
    assert not stale.exists() and live.exists() and foreign.exists()


def test_error_between_the_two_renames_puts_the_previous_results_back(workspace, monkeypatch):
    assert main(["run", "study.toml", "--out", "out", "--quiet"]) == 0
    old = snapshot(workspace / "out")

    def boom():
        raise RuntimeError("injected failure between the renames")

    monkeypatch.setattr(output_paths, "exchange", lambda a, b: False)
    monkeypatch.setattr(output_paths, "_between_renames", boom)
    with pytest.raises(RuntimeError, match="injected"):
        main(["run", "study.toml", "--out", "out", "--quiet", "--set", "spring.k_s_count=4"])
    assert snapshot(workspace / "out") == old and leftovers(workspace) == []


def test_full_disk_while_writing_is_one_message_and_keeps_the_previous_file(
        workspace, capsys, monkeypatch):
    import errno

    from sea_opt import evaluate

    (workspace / "c.csv").write_text(CANDIDATES)
    (workspace / "m.csv").write_text("previous metrics\n")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", "m.csv")

    monkeypatch.setattr(evaluate, "_evaluate_chunk", full)
    refused(["evaluate", "c.csv", "--out", "m.csv", *EVALUATE_FLAGS], capsys, workspace,
            "m.csv", "No space left on device")


def test_a_file_recorded_in_a_results_folder_keeps_it_replaceable(workspace, capsys):
    """A command that adds a file to a results folder records it in the marker; the folder
    stays replaceable. An unrecorded addition is refused (see test_foreign_file_...)."""
    assert main(["run", "study.toml", "--out", "mine", "--quiet"]) == 0
    (workspace / "mine" / "report.html").write_text("<html></html>\n")
    assert output_paths.foreign_entries(workspace / "mine") == ["report.html"]
    output_paths.record_in_results_folder(workspace / "mine", "report.html")
    assert output_paths.foreign_entries(workspace / "mine") == []
    assert main(["run", "study.toml", "--out", "mine", "--quiet"]) == 0
    assert not (workspace / "mine" / "report.html").exists()
