"""Checkpoints and --resume: a killed sweep continues to byte-identical results."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sea_opt import catalog, checkpoint, sweep
from sea_opt.cli import main
from sea_opt.errors import UserError
from sea_opt.study import load_config, pipeline
from sea_opt.study import setup as study_setup

from .test_study_config import BASE

ROOT = Path(__file__).resolve().parent.parent

MOTORS = list(catalog.load_motors())[:10]
"""The first 10 catalog motors (a fixed count, whatever rows the catalog gains)."""

STUDY = (BASE.replace('motors = ["kollmorgen-tbm-6025-a"]',
                      "motors = [" + ", ".join(f'"{m}"' for m in MOTORS) + "]")
         .replace("k_s_count = 8", "k_s_count = 1000")
         .replace('names = ["actuator_mass", "large_force_bandwidth"]',
                  'names = ["large_force_bandwidth", "impedance_max"]'))
"""10 motors x 2 leads x 1000 k_s x 2 gain targets = 40 000 candidates; LFB against impedance
(both rise with k_s) gives a front of about 800 designs."""

SETS = ["--set", "outputs.chunk_size=500"]
"""80 chunks: the killed run has most of them left when its first checkpoint appears."""

COUNTS = ("candidates", "valid", "feasible", "violations", "sole_violations", "front_size",
          "hypervolume", "ks_intervals", "chosen")


def write(tmp_path: Path, text: str = STUDY) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_sigkill_then_resume_gives_the_uninterrupted_bytes(tmp_path):
    study = write(tmp_path)
    out = tmp_path / "killed"
    ck = checkpoint.path_for(out)
    cmd = [sys.executable, "-m", "sea_opt.cli", "run", str(study), "--out", str(out), "--quiet",
           *SETS, "--set", "outputs.checkpoint_interval_s=0"]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not ck.exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()  # results are written only at the end, atomically
    meta = checkpoint.read_meta(ck)
    assert 0 < meta["next_start"] < meta["candidates"] == 40000
    assert main(["run", str(study), "--out", str(out), "--quiet", *SETS, "--resume",
                 "--set", "outputs.checkpoint_interval_s=0"]) == 0
    assert not ck.exists()  # removed once the results are in
    ref = tmp_path / "uninterrupted"
    assert main(["run", str(study), "--out", str(ref), "--quiet", *SETS]) == 0
    a, b = summary(out), summary(ref)
    assert a["resumed_from_candidate"] >= meta["next_start"] > 0
    assert b["resumed_from_candidate"] == 0
    for name in ("pareto.csv", "ks_intervals.csv"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    assert b["front_size"] > 100
    for k in COUNTS:
        assert a[k] == b[k], k


class Interrupted(Exception):
    pass


def test_resume_restores_front_buffer_sample_and_feasible_set(tmp_path, monkeypatch):
    """In process, with a tiny merge threshold so the checkpoint holds a running front and a
    part-filled buffer; every SweepResult array must come back bit for bit."""
    monkeypatch.setattr(sweep, "MERGE_ROWS", 64)
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 100"))
    s = study_setup.setup(load_config(study, ["outputs.chunk_size=97", "outputs.plot_sample=500"]),
                    study)
    ref = sweep.run_sweep(s, collect_feasible=10**6)
    ck = sweep.Checkpointing(path=tmp_path / "c.checkpoint.npz", interval_s=0.0, resume=True)
    real_save, saves = checkpoint.save, []

    def save_then_stop(*args):
        real_save(*args)
        saves.append(args[2]["next_start"])
        if len(saves) == 20:
            raise Interrupted

    monkeypatch.setattr(checkpoint, "save", save_then_stop)
    with pytest.raises(Interrupted):
        sweep.run_sweep(s, collect_feasible=10**6, checkpoint=ck)
    meta, state = checkpoint.load(ck.path, sweep.checkpoint_key(s))
    assert meta["next_start"] == 20 * 97 and state["front_index"].size > 0
    assert 0 < meta["buffered"] == state["buffer_index"].size
    monkeypatch.setattr(checkpoint, "save", real_save)
    res = sweep.run_sweep(s, collect_feasible=10**6, checkpoint=ck)
    assert res.resumed_from == 20 * 97
    for f in ("front_index", "front_f", "sample_index", "sample_f", "sample_feasible",
              "feasible_index"):
        a, b = getattr(res, f), getattr(ref, f)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), f
    for f in ("n", "n_valid", "n_feasible", "violations", "sole_violations"):
        assert getattr(res, f) == getattr(ref, f), f


def run_bad(tmp_path, capsys, argv, out):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert not out.exists()
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    return err


def interrupted_checkpoint(tmp_path, study, out, monkeypatch):
    """Leave a real checkpoint for `out` by stopping an in-process run after its first save."""
    real_save = checkpoint.save

    def save_then_stop(*args):
        real_save(*args)
        raise Interrupted

    monkeypatch.setattr(checkpoint, "save", save_then_stop)
    with pytest.raises(Interrupted):
        main(["run", str(study), "--out", str(out), "--quiet", *SETS,
              "--set", "outputs.checkpoint_interval_s=0"])
    monkeypatch.setattr(checkpoint, "save", real_save)
    assert checkpoint.path_for(out).exists()


def test_checkpoint_of_another_config_is_refused(tmp_path, capsys, monkeypatch):
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 50"))
    out = tmp_path / "out"
    interrupted_checkpoint(tmp_path, study, out, monkeypatch)
    err = run_bad(tmp_path, capsys, ["run", str(study), "--out", str(out), "--quiet", *SETS,
                                     "--resume", "--set", "requirements.force_required_N=310"],
                  out)
    assert str(checkpoint.path_for(out)) in err and "different config" in err
    assert checkpoint.path_for(out).exists()  # refused, not deleted
    # The checkpoint interval is not part of the key: the same config resumes with another.
    assert main(["run", str(study), "--out", str(out), "--quiet", *SETS, "--resume",
                 "--set", "outputs.checkpoint_interval_s=inf"]) == 0
    assert summary(out)["resumed_from_candidate"] > 0


def test_unreadable_checkpoint_is_refused(tmp_path, capsys):
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 5"))
    out = tmp_path / "out"
    checkpoint.path_for(out).write_bytes(b"not a checkpoint")
    err = run_bad(tmp_path, capsys, ["run", str(study), "--out", str(out), "--quiet",
                                     "--resume"], out)
    assert str(checkpoint.path_for(out)) in err and "not a sea-opt checkpoint" in err


def test_without_resume_a_stale_checkpoint_is_noted_and_replaced(tmp_path, capsys):
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 5"))
    out = tmp_path / "out"
    ck = checkpoint.path_for(out)
    ck.write_bytes(b"stale")
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    assert "pass --resume" in capsys.readouterr().err
    assert not ck.exists() and summary(out)["resumed_from_candidate"] == 0


def test_resume_without_a_checkpoint_starts_from_the_beginning(tmp_path):
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 5"))
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    assert summary(out)["resumed_from_candidate"] == 0 and summary(out)["candidates"] == 200


@pytest.mark.parametrize("value", ["-1", "nan", '"soon"'])
def test_bad_checkpoint_interval(tmp_path, capsys, value):
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 5"))
    out = tmp_path / "out"
    err = run_bad(tmp_path, capsys, ["run", str(study), "--out", str(out), "--quiet",
                                     "--set", f"outputs.checkpoint_interval_s={value}"], out)
    assert "outputs.checkpoint_interval_s" in err and "non-negative number or inf" in err
    assert not checkpoint.path_for(out).exists()


def test_resume_applies_to_design_sweeps_only(tmp_path, capsys):
    out = tmp_path / "paper"
    err = run_bad(tmp_path, capsys, ["run", str(ROOT / "studies" / "robinson1999-paper.toml"),
                                     "--out", str(out), "--quiet", "--resume"], out)
    assert "--resume" in err and "paper-reproduction" in err


def test_distributed_without_a_cluster_is_a_clear_error(tmp_path, capsys, monkeypatch):
    for var in ("JAX_COORDINATOR_ADDRESS", "SLURM_JOB_ID", "OMPI_MCA_orte_hnp_uri"):
        monkeypatch.delenv(var, raising=False)
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 5"))
    out = tmp_path / "out"
    err = run_bad(tmp_path, capsys, ["run", str(study), "--out", str(out), "--quiet",
                                     "--distributed"], out)
    assert "--distributed" in err


def test_checkpoint_round_trip_and_key_check(tmp_path):
    arrays = {"a": np.arange(5), "b": np.linspace(0, 1, 3)}
    checkpoint.save(tmp_path / "x.npz", "k", {"next_start": 3}, arrays)
    meta, got = checkpoint.load(tmp_path / "x.npz", "k")
    assert meta["next_start"] == 3 and got["b"].tobytes() == arrays["b"].tobytes()
    with pytest.raises(UserError, match="different config"):
        checkpoint.load(tmp_path / "x.npz", "another key")
    assert [f.name for f in tmp_path.iterdir()] == ["x.npz"]  # no temporary file left


def test_failure_after_the_sweep_resumes_without_sweeping_again(tmp_path, monkeypatch):
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 50"))
    ref = tmp_path / "ref"
    assert main(["run", str(study), "--out", str(ref), "--quiet", *SETS]) == 0
    out = tmp_path / "out"
    real = pipeline.ks_intervals

    def fail(s):
        raise Interrupted

    monkeypatch.setattr(pipeline, "ks_intervals", fail)  # a stage after the sweep fails
    with pytest.raises(Interrupted):
        main(["run", str(study), "--out", str(out), "--quiet", *SETS,
              "--set", "outputs.checkpoint_interval_s=0"])
    assert not out.exists()
    meta = checkpoint.read_meta(checkpoint.path_for(out))
    assert meta["next_start"] == meta["candidates"] == 2000  # the last chunk checkpointed
    monkeypatch.setattr(pipeline, "ks_intervals", real)
    assert main(["run", str(study), "--out", str(out), "--quiet", *SETS, "--resume"]) == 0
    assert summary(out)["resumed_from_candidate"] == 2000
    assert (out / "pareto.csv").read_bytes() == (ref / "pareto.csv").read_bytes()
    for k in COUNTS:
        assert summary(out)[k] == summary(ref)[k], k


def test_resume_refuses_a_checkpoint_it_cannot_use(tmp_path, capsys):
    """Runs that keep every candidate (candidates_parquet) are not checkpointed: --resume with
    a checkpoint present is an error naming the file and why, and the checkpoint is kept."""
    study = write(tmp_path, STUDY.replace("k_s_count = 1000", "k_s_count = 5"))
    out = tmp_path / "out"
    ck = checkpoint.path_for(out)
    ck.write_bytes(b"a checkpoint from an earlier run")
    err = run_bad(tmp_path, capsys, ["run", str(study), "--out", str(out), "--quiet",
                                     "--resume", "--set", "outputs.candidates_parquet=true"],
                  out)
    assert str(ck) in err and "candidates_parquet" in err
    assert ck.read_bytes() == b"a checkpoint from an earlier run"
