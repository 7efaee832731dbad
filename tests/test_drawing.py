"""sea_opt.plots.drawing: figures queued to the drawing process come out byte for byte as
drawn here, its errors reach the study, a dead process costs nothing but time, and it never
runs the caller's script."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sea_opt.parallel import usable_cores
from sea_opt.plots import drawing
from sea_opt.plots.study import lfb_figure
from tests import drawing_probe

ROOT = Path(__file__).resolve().parents[1]

needs_two_cores = pytest.mark.skipif(
    usable_cores() < 2, reason="the drawing process starts only with two or more usable cores")


@pytest.fixture
def fresh_process(monkeypatch):
    """A drawing process of this test's own (the module's process is put back after)."""
    monkeypatch.setattr(drawing, "_process", None)
    monkeypatch.setattr(drawing, "_failed", False)
    drawing.start()
    proc = drawing._process
    assert proc is not None and proc.alive
    yield proc
    proc.close()


def _lfb_args(path: Path, label: str) -> tuple:
    freq = np.geomspace(0.1, 1000.0, 50)
    force = np.vstack([750.0 / (1 + (freq / 10.0) ** 2), 900.0 / (1 + (freq / 20.0) ** 2)])
    return (path, freq, force, [f"{label} a", f"{label} b"], 750.0, 8.0, False)


@needs_two_cores
def test_a_figure_from_the_drawing_process_has_the_bytes_of_one_drawn_here(tmp_path,
                                                                           fresh_process):
    lfb_figure(*_lfb_args(tmp_path / "here.png", "design"))
    with drawing.Batch() as batch:
        batch.add(lfb_figure, *_lfb_args(tmp_path / "there.png", "design"))
        job = batch._jobs[-1]
        # held by the process (it takes one job at a time; nothing is left to take back)
        assert fresh_process.take_back() is None
    assert not job.lost and fresh_process.alive  # drawn there, not redrawn here
    assert (tmp_path / "there.png").read_bytes() == (tmp_path / "here.png").read_bytes()


@needs_two_cores
def test_figures_not_yet_taken_are_drawn_here_and_every_one_once(tmp_path, fresh_process):
    log = tmp_path / "drawn.log"
    names = [f"figure-{q}" for q in range(8)]
    with drawing.Batch() as batch:
        for name in names:
            batch.add(drawing_probe.record, log, name)
    drawn = drawing_probe.drawn_by(log)
    assert sorted(drawn) == sorted(names)
    assert all(len(pids) == 1 for pids in drawn.values())  # each once
    by = {pids[0] for pids in drawn.values()}
    assert os.getpid() in by and len(by) == 2  # some here, some by the drawing process
    assert fresh_process.alive


@needs_two_cores
def test_shared_figures_have_the_bytes_of_figures_drawn_alone(tmp_path, fresh_process):
    with drawing.Batch() as batch:
        for q in range(6):
            batch.add(lfb_figure, *_lfb_args(tmp_path / f"f{q}.png", f"design {q}"))
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"f{q}.png" for q in range(6)]
    for q in range(6):  # the same figure drawn here, alone: same bytes
        lfb_figure(*_lfb_args(tmp_path / "check.png", f"design {q}"))
        assert (tmp_path / f"f{q}.png").read_bytes() == (tmp_path / "check.png").read_bytes()


@needs_two_cores
def test_an_error_in_the_drawing_process_is_raised_by_the_batch(tmp_path, fresh_process):
    missing = tmp_path / "no-such-folder" / "lfb.png"
    batch = drawing.Batch()
    batch.add(lfb_figure, *_lfb_args(missing, "design"))
    with pytest.raises(FileNotFoundError) as err:
        # first, the process (this job is its own: nothing left to take back)
        assert fresh_process.take_back() is None
        batch.finish()
    assert "drawing process" in "".join(getattr(err.value, "__notes__", []))
    assert fresh_process.alive  # one figure's error does not end the process


@needs_two_cores
def test_a_dead_drawing_process_leaves_its_figures_to_be_drawn_here(tmp_path,
                                                                    fresh_process):
    fresh_process._proc.kill()
    fresh_process._proc.wait()
    with drawing.Batch() as batch:
        for q in range(3):
            batch.add(lfb_figure, *_lfb_args(tmp_path / f"f{q}.png", f"design {q}"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f0.png", "f1.png", "f2.png"]
    assert drawing._failed  # and later figures are drawn here from the start


@needs_two_cores
def test_a_batch_left_by_an_error_draws_nothing_more(tmp_path, fresh_process):
    with pytest.raises(KeyError), drawing.Batch() as batch:
        for q in range(6):
            batch.add(lfb_figure, *_lfb_args(tmp_path / f"f{q}.png", f"design {q}"))
        raise KeyError("the study failed")
    drawn = {p.name for p in tmp_path.iterdir()}
    assert drawn == {"f0.png"}  # the queued ones were dropped, the one being drawn finished
    assert fresh_process.alive
    # and nothing is written afterwards: the process is idle
    with drawing.Batch() as batch:
        batch.add(lfb_figure, *_lfb_args(tmp_path / "after.png", "design"))
    assert {p.name for p in tmp_path.iterdir()} == drawn | {"after.png"}


@needs_two_cores
def test_the_drawing_process_never_runs_the_callers_script(tmp_path):
    """A script without a `__main__` guard (multiprocessing's spawn would run it again in the
    child, study and all): its top level runs once, and the drawing process draws."""
    script = tmp_path / "user_script.py"
    marker, log = tmp_path / "top-level.log", tmp_path / "drawn.log"
    script.write_text(textwrap.dedent(f"""
        import os
        from pathlib import Path
        from sea_opt.plots import drawing
        from tests import drawing_probe
        with open({str(marker)!r}, "a") as fh:
            fh.write(f"{{os.getpid()}}\\n")
        drawing.start()
        assert drawing._process is not None
        with drawing.Batch() as batch:
            batch.add(drawing_probe.record, Path({str(log)!r}), "a", 0.0)
            assert drawing._process.take_back() is None  # sent to the process
        print(os.getpid())
    """))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    script_pid = int(out.stdout.split()[-1])
    assert marker.read_text().split() == [str(script_pid)]  # the top level ran once
    drawn = drawing_probe.drawn_by(log)
    assert list(drawn) == ["a"] and drawn["a"][0] != script_pid  # by the drawing process


def test_with_no_drawing_process_figures_are_drawn_in_order_here(tmp_path, monkeypatch):
    monkeypatch.setattr(drawing, "_process", None)
    monkeypatch.setattr(drawing, "_failed", True)
    drawing.start()  # a failed process is not started again
    assert drawing._process is None
    order = []
    with drawing.Batch() as batch:
        for q in range(3):
            batch.add(order.append, q)
        assert order == [0, 1, 2]  # drawn at once, in order


@needs_two_cores
def test_an_error_drawing_here_waits_for_the_process_and_is_raised(tmp_path, fresh_process):
    """The figures the batch takes back are drawn here; one failing there stops the batch at
    once, and the figure the process holds is waited for (nothing written afterwards)."""
    def fail(*_):
        raise ValueError("a figure drawn here failed")

    with pytest.raises(ValueError, match="drawn here failed"), drawing.Batch() as batch:
        batch.add(lfb_figure, *_lfb_args(tmp_path / "first.png", "design"))
        batch.add(fail)  # queued, taken back by finish, raised here
    assert [p.name for p in tmp_path.iterdir()] == ["first.png"]
    assert fresh_process.alive


@needs_two_cores
def test_matplotlib_settings_changed_by_the_caller_reach_the_drawing_process(tmp_path,
                                                                            fresh_process):
    import matplotlib

    lfb_figure(*_lfb_args(tmp_path / "default.png", "design"))
    with matplotlib.rc_context({"lines.linewidth": 4.0, "font.size": 13}):
        lfb_figure(*_lfb_args(tmp_path / "here.png", "design"))
        with drawing.Batch() as batch:
            batch.add(lfb_figure, *_lfb_args(tmp_path / "there.png", "design"))
            job = batch._jobs[-1]
            assert fresh_process.take_back() is None  # drawn by the process
    assert not job.lost and fresh_process.alive
    assert (tmp_path / "here.png").read_bytes() != (tmp_path / "default.png").read_bytes()
    assert (tmp_path / "there.png").read_bytes() == (tmp_path / "here.png").read_bytes()


@needs_two_cores
def test_closing_the_drawing_process_is_not_a_failure(fresh_process):
    fresh_process.close()
    fresh_process._reader.join(timeout=10)
    assert fresh_process._proc.returncode == 0  # it ended on its own when its pipe closed
    assert not drawing._failed
