"""`sea-opt run --distributed` with two real processes on this machine: a localhost
coordinator, CPU collectives (gloo). The front and pareto.csv must be byte-identical to one
process (the kernel is elementwise; sea_opt.batching gathers every chunk to every process)."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

from .test_study_config import BASE

ROOT = Path(__file__).resolve().parents[1]
STUDY = (BASE.replace('names = ["actuator_mass", "large_force_bandwidth"]',
                      'names = ["actuator_mass", "large_force_bandwidth", "impedance_max"]')
         .replace('motors = ["kollmorgen-tbm-6025-a"]',
                  'motors = ["kollmorgen-tbm-6025-a", "kollmorgen-tbm-6051-a"]')
         .replace("k_s_count = 8", "k_s_count = 24")
         .replace("[outputs]\n", "[outputs]\nchunk_size = 64\n"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "sea_opt.cli", "run", *args, "--quiet"]


def test_two_processes_give_the_one_process_bytes(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    one = subprocess.run(_cli(str(study), "--out", str(tmp_path / "one")), env=env,
                         capture_output=True, text=True, timeout=300)
    assert one.returncode == 0, one.stderr[-2000:]
    port = _free_port()
    procs = [subprocess.Popen(_cli(str(study), "--out", str(tmp_path / f"p{i}"),
                                   "--distributed", "--coordinator", f"localhost:{port}",
                                   "--num-processes", "2", "--process-id", str(i)),
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for i in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
    want = (tmp_path / "one" / "pareto.csv").read_bytes()
    ref = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert ref["front_size"] > 3  # a front worth comparing
    for i in range(2):
        out = tmp_path / f"p{i}"
        assert (out / "pareto.csv").read_bytes() == want
        got = json.loads((out / "summary.json").read_text())
        assert got["devices"] == 2 and ref["devices"] == 1  # really split over 2 processes
        for key in ("candidates", "valid", "feasible", "violations", "front_size",
                    "normalization", "hypervolume", "chosen"):
            assert got[key] == ref[key], key


def test_coordinator_flags_go_together(tmp_path, capsys):
    from sea_opt.cli import main

    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    assert main(["run", str(study), "--out", str(tmp_path / "o"), "--coordinator",
                 "localhost:1", "--quiet"]) == 2
    assert "go together" in capsys.readouterr().err and not (tmp_path / "o").exists()
