"""Fault injection: bad inputs against every `sea-opt` command, and what each must do.

Every case runs in a fresh sandbox folder holding the files it needs, a user's file and
another study's results. It checks:
- the exit status (2 for a user error, 0 where the input is legitimately fine);
- no traceback and no NumPy warning or `np.float64(...)` in what the command prints;
- a refusal is at most two lines and names the offending key, flag or path;
- every file that existed before is byte-identical afterwards (outputs of a successful case
  excepted), and nothing appeared outside the case's own folder.

Cases run in a worker process that imports sea-opt once (fast) under a memory cap and a
per-case time limit (a case that hangs or runs out of memory fails and the worker is
restarted); a few run as their own process (pipes, signals, start-up time).

    python benchmarks/fault_injection.py            # all cases; prints handled / failed
    python benchmarks/fault_injection.py -k name    # only cases whose name holds 'name'
    python benchmarks/fault_injection.py --root ../other-checkout   # test another checkout
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
"""This checkout: the helpers that lay out the cases import from it."""
ROOT = Path(os.environ.get("SEA_OPT_FAULT_ROOT", HERE)).resolve()
"""The checkout under test (--root; default this one)."""

TIME_LIMIT_S = 45.0
"""Per in-process case; a job that would hang (a huge delay line) fails here."""

MEMORY_LIMIT_BYTES = 4 << 30
"""Address-space cap of the worker: a job that would allocate far more fails, not the machine."""

STUDY = """\
[study]
name = "tiny"
[parts]
motors = ["kollmorgen-tbm-6025-a"]
[transmission]
leads_mm = [2, 5]
screw_diameter_mm = 12
screw_length_mm = 200
nut_mass_g = 100
[spring]
k_s_min_N_per_m = 1e4
k_s_max_N_per_m = 1e7
k_s_count = 3
[gains]
omega_c_hz = [20, 35]
zeta_c = [0.7]
[requirements]
force_required_N = 300
operational_bandwidth_hz = 5
[objectives]
names = ["actuator_mass", "large_force_bandwidth"]
[outputs]
plots = false
"""
"""12 candidates, plots off: a run takes about a second once compiled."""

VERIFY = """
[verify]
sample_rate_hz = 1000
max_candidates = 50
"""

CANDIDATES = ("m_m,b_m,k_s,K_p,K_d,F_sat,V_sat\n"
              "128,635,315000,9,0.002,1350,0.25\n"
              "2,40,20000,4,0.01,500,1\n")
EVAL = ["--force-required", "750", "--stiction-force", "50", "--impedance-band-hz", "5"]
PLANT = ["--m-m-kg", "128", "--b-m-N-s-per-m", "635", "--k-s-N-per-m", "315000",
         "--F-sat-N", "1350", "--V-sat-m-per-s", "0.25"]
SIM = [*PLANT, "--K-p", "9", "--K-d-s", "0.002", "--duration-s", "0.05", "--amplitude-N", "100"]
DESIGN_TOML = """\
[plant]
m_m_kg = 128.0
b_m_N_s_per_m = 635.0
k_s_N_per_m = 315000.0
F_sat_N = 1350.0
V_sat_m_per_s = 0.25
[gains]
K_p = 9.0
K_d_s = 0.002
"""
TRAJECTORY = "t,F_d\n0,0\n0.01,100\n0.05,100\n"
MOTOR_HEADER = ("name,manufacturer,part_number,construction,nominal_voltage_V,"
                "rotor_inertia_g_cm2,torque_constant_mN_m_per_A,continuous_torque_mN_m,"
                "peak_torque_mN_m,peak_torque_basis,no_load_speed_rpm,speed_basis,mass_g,"
                "terminal_resistance_ohm,thermal_resistance_K_per_W,source,source_url\n")
MOTOR_ROW = ("test-motor,acme,T1,housed,48,{J},91,224,2080,stall torque,5000,no-load speed,"
             "390,0.5,8.5,hand-written test row,https://example.invalid\n")
FIT_K_S = ["--k-s-N-per-m", "2e4"]


@functools.lru_cache(maxsize=4)
def step_log(gap_s: float = 0.0) -> str:
    """A synthetic step response of the fixed-load plant (m_m 2 kg, b_m 40 N s/m, k_s 2e4 N/m,
    F_sat 500 N) sampled at 500 Hz, with an optional gap in its time column."""
    sys.path.insert(0, str(HERE))
    import numpy as np

    from sea_opt.logs import SyntheticTruth, synthetic_step_log, synthetic_trajectory

    truth = SyntheticTruth(m_m=2.0, b_m=40.0, k_s=2.0e4, F_sat=500.0, V_sat=1.0, F_c=1.0,
                           delay_s=0.004, command_gain=1.0)
    times, levels = np.array([0.0, 0.05, 0.25]), np.array([0.0, 100.0, 0.0])
    traj = synthetic_trajectory(truth, times, levels, 0.45)
    log = synthetic_step_log(traj, truth, times, levels, 0.45, np.random.default_rng(1),
                             noise_std=0.5, quantum=0.1)
    t = np.array(log.t)
    if gap_s:
        t[len(t) // 2:] += gap_s
    rows = [f"{a!r},{b!r},{c!r}" for a, b, c in zip(t.tolist(), np.asarray(log.F_m_cmd).tolist(),
                                                     np.asarray(log.F_l).tolist(), strict=True)]
    return "t,F_m_cmd,F_l\n" + "\n".join(rows) + "\n"


@dataclass
class Case:
    """One bad (or good) input: files to lay out, the command, and what must happen."""

    name: str
    group: str
    argv: list[str]
    files: dict[str, str | bytes | Callable[[Path], None]] = field(default_factory=dict)
    code: int | tuple[int, ...] = 2
    needles: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    """Paths (relative to the work folder) a successful case may create or replace."""
    removes: tuple[str, ...] = ()
    """Paths (relative to the work folder) a successful case must remove (marked leftovers)."""
    check: Callable[[Path, str], str | None] | None = None
    """Extra check (work folder, stderr) -> a failure reason or None."""
    warn: bool = True
    """With code (0, 2): an accepted input must be warned about, naming the needles."""
    owner: str = "13a"
    """Which half of the issue the class belongs to (13a: file safety, 13b: the rest)."""


def study(text: str = STUDY, name: str = "study.toml") -> dict:
    return {name: text}


def with_study(text: str, **more) -> dict:
    return {"study.toml": text, **more}


def replace_study(old: str, new: str) -> str:
    assert old in STUDY, old
    return STUDY.replace(old, new, 1)


def _fifo(p: Path) -> None:
    os.mkfifo(p)


def _socket(p: Path) -> None:
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(p))
    s.close()


def _symlink_to(target: str) -> Callable[[Path], None]:
    return lambda p: os.symlink(target, p)


def _hardlink_to(target: str) -> Callable[[Path], None]:
    return lambda p: os.link(p.parent / target, p)


def _folder(*names: str, marker: str | None = None) -> Callable[[Path], None]:
    def make(p: Path) -> None:
        p.mkdir()
        for n in names:
            (p / n).write_text("a user's file\n")
        if marker is not None:
            (p / ".sea-opt-results.json").write_text(marker)
    return make


def _results_folder() -> Callable[[Path], None]:
    sys.path.insert(0, str(HERE))
    from sea_opt.output_paths import manifest_text

    return _folder("pareto.csv", marker=manifest_text("tiny", "design-sweep", ["pareto.csv"]))


def _csv_status(path: str, pattern: str):
    def check(work: Path, err: str) -> str | None:
        import csv

        with open(work / path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        hit = [r for r in rows if re.search(pattern, r["status"])]
        if not hit:
            return f"no row of {path} has a status matching {pattern!r}: " + \
                   "; ".join(r["status"] for r in rows)
        return None
    return check


def _summary_says(*keys: str):
    def check(work: Path, err: str) -> str | None:
        p = work / "out" / "summary.json"
        if not p.exists():
            return "no summary.json written"
        text = p.read_text()
        missing = [k for k in keys if k not in text]
        return f"summary.json does not mention {missing}" if missing else None
    return check


def _gone(kept: tuple[str, ...] = ()):
    def check(work: Path, err: str) -> str | None:
        lost = [n for n in kept if not (work / n).exists()]
        if lost:
            return f"removed a file sea-opt did not mark: {lost}"
        return None
    return check


def cases() -> list[Case]:  # noqa: C901 - a table of cases
    C: list[Case] = []
    add = C.append
    run = ["run", "study.toml", "--quiet"]

    # ---- 13a: study.name as a path ---------------------------------------------------------
    for label, name in (("dot", "."), ("dotdot", ".."), ("abs", "@ABS@/victim"), ("nested", "a/b"),
                        ("up2", "../../x"), ("nul", "a\\u0000b"), ("empty", ""), ("space", "x y"),
                        ("hidden", ".hidden"), ("backslash", "a\\\\b"), ("newline", "a\\nb"),
                        ("long", "n" * 150), ("unicode", "\u00e9tude")):
        add(Case(f"study.name {label} in file", "traversal", run,
                 study(replace_study('name = "tiny"', f'name = "{name}"')),
                 needles=("study.name",)))
    for label, value in (("up2", "../../x"), ("dot", "."), ("abs", "@ABS@/victim"),
                         ("nested", "a/b"), ("toml-empty", '""')):
        add(Case(f"--set study.name {label}", "traversal",
                 [*run, "--set", f"study.name={value}"], study(), needles=("study.name",)))

    # ---- 13a: run --out onto folders sea-opt did not write ---------------------------------
    for label, maker in (("thesis", _folder("chapter1.tex", "refs.bib")),
                         ("hidden file only", _folder(".keep")),
                         ("old results without marker", _folder("summary.json", "pareto.csv")),
                         ("marker that is not sea-opt's", _folder("x.txt", marker="{}")),
                         ("marker that is not JSON", _folder("x.txt", marker="garbage"))):
        add(Case(f"run --out foreign folder: {label}", "foreign folder",
                 [*run, "--out", "target"], {**study(), "target": maker},
                 needles=("--out target",)))
    for label, out in (("the study's own folder", "@WORK@"), ("current folder", "."),
                       ("parent folder", ".."), ("results root", "results"),
                       ("folder of the study", "studies")):
        files = study() if label != "folder of the study" else {
            "studies": _folder(), "studies/s.toml": STUDY}
        argv = [*run, "--out", out] if label != "folder of the study" else \
            ["run", "studies/s.toml", "--quiet", "--out", "studies"]
        add(Case(f"run --out {label}", "foreign folder", argv, files, needles=("--out",)))
    add(Case("run --out a results folder a user added a file to", "foreign folder",
             [*run, "--out", "target"],
             {**study(), "target": _results_folder(), "target/analysis.ipynb": "mine\n"},
             needles=("--out target", "analysis.ipynb")))
    add(Case("run --out a results folder a user added a subfolder to", "foreign folder",
             [*run, "--out", "target"],
             {**study(), "target": _results_folder(), "target/extra": _folder("x")},
             needles=("--out target", "extra")))
    add(Case("run --out a symlink to a results folder", "foreign folder",
             [*run, "--out", "link"],
             {**study(), "real": _results_folder(), "link": _symlink_to("real")},
             needles=("--out link", "symbolic link")))
    add(Case("run --out a results folder holding the motors CSV", "foreign folder",
             ["run", "own/study.toml", "--quiet", "--out", "own"],
             {"own": _results_folder(),
              "own/study.toml": STUDY.replace("[parts]", '[parts]\nmotors_csv = "m.csv"'),
              "own/m.csv": MOTOR_HEADER + MOTOR_ROW.format(J=44)},
             needles=("--out own", "input")))

    # ---- 13a: a file (or no name) where a folder or file is expected ------------------------
    for label, out, needle in (("the study file", "study.toml", "is a file"),
                               ("a user's file", "notes.txt", "is a file"),
                               ("below a file", "notes.txt/x", "is a file"),
                               ("empty", "", "--out ''"),
                               ("missing parent", "no/such/dir", "does not exist"),
                               ("long name", "r" * 240, "longer than")):
        add(Case(f"run --out {label}", "file as out", [*run, "--out", out],
                 {**study(), "notes.txt": "a user's file\n"}, needles=(needle,)))
    ev = ["evaluate", "c.csv", *EVAL]
    for label, out, needle in (("a folder", "sub", "is a folder"), ("empty", "", "--out ''"),
                               ("dot", ".", "folder name"), ("trailing slash", "new/",
                                                              "folder name"),
                               ("missing parent", "no/m.csv", "does not exist"),
                               ("below a file", "notes.txt/m.csv", "is a file"),
                               ("long name", "m" * 240 + ".csv", "longer than"),
                               ("newline in a missing folder", "a\nb/m.csv", "does not exist")):
        add(Case(f"evaluate --out {label}", "file as out", [*ev, "--out", out],
                 {"c.csv": CANDIDATES, "sub": _folder("x"), "notes.txt": "a user's file\n"},
                 needles=(needle,)))
    for label, out, needle in (("a folder", "sub", "is a folder"), ("dotdot", "..",
                                                                     "folder name"),
                               ("missing parent", "no/t.csv", "does not exist")):
        add(Case(f"simulate --out {label}", "file as out", ["simulate", *SIM, "--out", out],
                 {"sub": _folder("x")}, needles=(needle,)))
        add(Case(f"simulate --plot {label}", "file as out",
                 ["simulate", *SIM, "--out", "t.csv", "--plot", out.replace(".csv", ".png")],
                 {"sub": _folder("x")}, needles=("--plot", needle)))
    for flag in ("--out", "--plant-out"):
        for label, out, needle in (("a folder", "sub", "is a folder"),
                                   ("missing parent", "no/f", "does not exist"),
                                   ("below a file", "log.csv/f", "is a file")):
            add(Case(f"fit {flag} {label}", "file as out",
                     ["fit", "log.csv", *FIT_K_S, flag, out],
                     {"log.csv": step_log, "sub": _folder("x")}, needles=(flag, needle)))

    # ---- 13a: an output that is an input ---------------------------------------------------
    add(Case("evaluate --out = candidates", "input as output", [*ev, "--out", "c.csv"],
             {"c.csv": CANDIDATES}, needles=("--out c.csv", "input")))
    add(Case("evaluate --out = ./candidates", "input as output", [*ev, "--out", "./c.csv"],
             {"c.csv": CANDIDATES}, needles=("--out ./c.csv", "input")))
    add(Case("evaluate --out = hard link of candidates", "input as output",
             [*ev, "--out", "h.csv"], {"c.csv": CANDIDATES, "h.csv": _hardlink_to("c.csv")},
             needles=("--out h.csv", "input")))
    add(Case("evaluate --out = absolute candidates", "input as output",
             [*ev, "--out", "@WORK@/c.csv"], {"c.csv": CANDIDATES}, needles=("input",)))
    add(Case("simulate recorded --out = trajectory", "input as output",
             ["simulate", *SIM, "--scenario", "recorded", "--trajectory", "cmd.csv",
              "--out", "cmd.csv"], {"cmd.csv": TRAJECTORY}, needles=("--out cmd.csv",)))
    add(Case("simulate --plot = trajectory", "input as output",
             ["simulate", *SIM, "--scenario", "recorded", "--trajectory", "cmd.png",
              "--out", "t.csv", "--plot", "cmd.png"], {"cmd.png": TRAJECTORY},
             needles=("--plot cmd.png",)))
    add(Case("simulate --out = design file", "input as output",
             ["simulate", "--design", "d.toml", "--duration-s", "0.05", "--out", "d.toml"],
             {"d.toml": DESIGN_TOML}, needles=("--out d.toml", "--design")))
    for flag in ("--out", "--plant-out"):
        add(Case(f"fit {flag} = log", "input as output",
                 ["fit", "log.csv", *FIT_K_S, flag, "log.csv"], {"log.csv": step_log},
                 needles=(f"{flag} log.csv", "input")))
    add(Case("fit --out = validation log", "input as output",
             ["fit", "log.csv", "--validate", "v.csv", *FIT_K_S, "--out", "v.csv"],
             {"log.csv": step_log, "v.csv": step_log}, needles=("--out v.csv", "--validate")))
    add(Case("run checkpoint path = the study file", "input as output",
             ["run", "x.checkpoint.npz", "--quiet", "--out", "x"], {"x.checkpoint.npz": STUDY},
             needles=("checkpoint", "input")))

    # ---- 13a: two outputs, one path --------------------------------------------------------
    add(Case("simulate --out X --plot X", "duplicate outputs",
             ["simulate", *SIM, "--out", "t.png", "--plot", "t.png"], {},
             needles=("--out t.png", "--plot t.png")))
    add(Case("simulate --out X --plot ./X", "duplicate outputs",
             ["simulate", *SIM, "--out", "t.png", "--plot", "./t.png"], {},
             needles=("--plot ./t.png",)))
    for a, b in (("--out", "--plant-out"), ("--plant-out", "--plot"), ("--out", "--plot")):
        add(Case(f"fit {a} X {b} X", "duplicate outputs",
                 ["fit", "log.csv", *FIT_K_S, a, "x.png", b, "x.png"], {"log.csv": step_log},
                 needles=(f"{a} x.png", f"{b} x.png")))

    # ---- 13a: targets that are not regular files or folders --------------------------------
    for label, maker, needle in (("a FIFO", _fifo, "not a regular file"),
                                 ("a socket", _socket, "not a regular file"),
                                 ("a symlink", _symlink_to("notes.txt"), "symbolic link"),
                                 ("a dangling symlink", _symlink_to("nowhere"),
                                  "symbolic link")):
        add(Case(f"evaluate --out {label}", "non-regular target", [*ev, "--out", "special"],
                 {"c.csv": CANDIDATES, "notes.txt": "a user's file\n", "special": maker},
                 needles=("--out special", needle)))
    add(Case("run --out a FIFO", "non-regular target", [*run, "--out", "special"],
             {**study(), "special": _fifo}, needles=("--out special", "not a folder")))
    add(Case("simulate --plot a FIFO", "non-regular target",
             ["simulate", *SIM, "--out", "t.csv", "--plot", "special"], {"special": _fifo},
             needles=("--plot special",)))
    add(Case("fit --out a FIFO", "non-regular target",
             ["fit", "log.csv", *FIT_K_S, "--out", "special"],
             {"log.csv": step_log, "special": _fifo}, needles=("--out special",)))
    add(Case("run checkpoint path is a folder", "non-regular target", [*run, "--out", "o"],
             {**study(), "o.checkpoint.npz": _folder()}, needles=("checkpoint", "is a folder")))

    # ---- 13a: leftovers of killed runs, and what is legitimately fine -----------------------
    host = _host()
    add(Case("run cleans marked leftovers, keeps foreign look-alikes", "leftovers",
             [*run, "--out", "out"],
             {**study(), "out": _results_folder(),
              f".out.sea-opt-{host}-999999999-0123abcd.tmp": _results_folder(),
              f".out.sea-opt-{host}-999999999-0123abcd.old": _results_folder(),
              f".out.checkpoint.npz.sea-opt-{host}-999999999-0123abcd.tmp": "partial",
              ".out.old-12345": _folder("user-file"), ".out.abc.tmp": "not ours"},
             code=0, outputs=("out",), removes=(
                 f".out.sea-opt-{host}-999999999-0123abcd.tmp",
                 f".out.sea-opt-{host}-999999999-0123abcd.old",
                 f".out.checkpoint.npz.sea-opt-{host}-999999999-0123abcd.tmp"),
             check=_gone(kept=(".out.old-12345", ".out.abc.tmp"))))
    add(Case("run after a kill inside the swap window", "leftovers", [*run, "--out", "out"],
             {**study(), f".out.sea-opt-{host}-999999999-0123abcd.old": _results_folder(),
              f".out.sea-opt-{host}-999999999-4567cdef.tmp": _results_folder()},
             code=0, outputs=("out",), removes=(
                 f".out.sea-opt-{host}-999999999-0123abcd.old",
                 f".out.sea-opt-{host}-999999999-4567cdef.tmp"),
             check=_gone(kept=("out",))))
    add(Case("run into a new folder", "fine", [*run, "--out", "out"], study(), code=0,
             outputs=("out",)))
    add(Case("run replaces its own results", "fine", [*run, "--out", "out"],
             {**study(), "out": _results_folder()}, code=0, outputs=("out",)))
    add(Case("run into an empty folder", "fine", [*run, "--out", "out"],
             {**study(), "out": _folder()}, code=0, outputs=("out",)))
    add(Case("run default results/<name>", "fine", run, study(), code=0,
             outputs=("results/tiny",)))
    add(Case("evaluate replaces its previous output", "fine", [*ev, "--out", "m.csv"],
             {"c.csv": CANDIDATES, "m.csv": "old output\n"}, code=0, outputs=("m.csv",)))
    add(Case("evaluate into a new file", "fine", [*ev, "--out", "m.csv"], {"c.csv": CANDIDATES},
             code=0, outputs=("m.csv",)))
    add(Case("simulate with plot", "fine",
             ["simulate", *SIM, "--out", "t.csv", "--plot", "t.png"], {}, code=0,
             outputs=("t.csv", "t.png")))
    add(Case("simulate recorded", "fine",
             ["simulate", *SIM, "--scenario", "recorded", "--trajectory", "cmd.csv", "--out",
              "t.csv"], {"cmd.csv": TRAJECTORY}, code=0, outputs=("t.csv",)))
    add(Case("fit with every output", "fine",
             ["fit", "log.csv", *FIT_K_S, "--max-iter", "20", "--out", "f.json", "--plant-out",
              "p.toml", "--quiet"], {"log.csv": step_log}, code=0,
             outputs=("f.json", "p.toml")))
    add(Case("catalog", "fine", ["catalog"], {}, code=0))
    add(Case("catalog --sources", "fine", ["catalog", "--sources"], {}, code=0))
    add(Case("catalog --motors-csv", "fine", ["catalog", "--motors-csv", "m.csv"],
             {"m.csv": MOTOR_HEADER + MOTOR_ROW.format(J=44)}, code=0))

    # ---- inputs that were handled before (they must stay handled) --------------------------
    for label, edit, needle in (
            ("unknown key", ("k_s_count = 3", "k_s_cont = 3"), "spring.k_s_cont"),
            ("wrong type", ("k_s_count = 3", 'k_s_count = "three"'), "spring.k_s_count"),
            ("negative mass", ("nut_mass_g = 100", "nut_mass_g = -1"), "transmission.nut_mass_g"),
            ("not TOML", ("[spring]", "[spring"), "TOML"),
            ("unknown section", ("[outputs]", "[output]"), "output"),
            ("unknown motor", ('"kollmorgen-tbm-6025-a"', '"nope"'), "nope"),
            ("missing section", ("[study]\nname = \"tiny\"\n", ""), "study"),
            ("k_s range reversed", ("k_s_min_N_per_m = 1e4", "k_s_min_N_per_m = 1e8"),
             "spring.k_s_min_N_per_m")):
        add(Case(f"run config: {label}", "config", run, study(replace_study(*edit)),
                 needles=(needle, "study.toml"), owner="kept"))
    add(Case("run missing study file", "config", ["run", "none.toml"], {},
             needles=("none.toml",), owner="kept"))
    add(Case("run study is a folder", "config", ["run", "sub"], {"sub": _folder()},
             needles=("sub",), owner="kept"))
    add(Case("run --set without '='", "config", [*run, "--set", "novalue"], study(),
             needles=("section.key=value",), owner="kept"))
    add(Case("run --set unknown section", "config", [*run, "--set", "nosection.x=1"],
             study(), needles=("nosection",), owner="kept"))
    add(Case("run --resume with a garbage checkpoint", "config",
             [*run, "--out", "o", "--resume"], {**study(), "o.checkpoint.npz": b"garbage"},
             needles=("o.checkpoint.npz",), owner="kept"))
    for label, content, needle in (
            ("missing column", "m_m,b_m\n1,2\n", "k_s"),
            ("bad cell", CANDIDATES.replace("128", "abc", 1), None),
            ("empty file", "", "empty"),
            ("ragged row", CANDIDATES + "1,2\n", "row 4"),
            ("duplicate column", "m_m,m_m\n1,2\n", "twice"),
            ("binary", b"\xff\xfe\x00\x01", "UTF-8")):
        add(Case(f"evaluate input: {label}", "csv", [*ev, "--out", "m.csv"],
                 {"c.csv": content}, needles=(needle,) if needle else (),
                 code=0 if needle is None else 2, outputs=("m.csv",), owner="kept"))
    add(Case("evaluate missing input", "csv", ["evaluate", "no.csv", *EVAL, "--out",
                                                      "m.csv"], {}, needles=("no.csv",),
             owner="kept"))
    add(Case("evaluate bad flag value", "messages", ["evaluate", "c.csv", "--out", "m.csv",
                                                         "--force-required", "abc", *EVAL[2:]],
             {"c.csv": CANDIDATES}, needles=("--force-required",), owner="13b"))
    add(Case("simulate missing plant value", "flags",
             ["simulate", "--m-m-kg", "1", "--out", "t.csv"], {}, needles=("--k-s-N-per-m",),
             owner="kept"))
    add(Case("simulate K_p <= -1", "flags",
             ["simulate", *PLANT, "--K-p", "-2", "--K-d-s", "0", "--out", "t.csv"], {},
             needles=("K_p",), owner="kept"))
    add(Case("simulate bad design file", "flags",
             ["simulate", "--design", "d.toml", "--out", "t.csv"],
             {"d.toml": "[plant]\nm_m_kg = 'heavy'\n"}, needles=("plant.m_m_kg",), owner="kept"))
    add(Case("fit log missing column", "csv", ["fit", "log.csv", *FIT_K_S],
             {"log.csv": "t,F_l\n0,1\n0.1,2\n"}, needles=("F_m_cmd",), owner="kept"))
    add(Case("fit log fitted and held out", "flags",
             ["fit", "log.csv", "--validate", "log.csv", *FIT_K_S], {"log.csv": step_log},
             needles=("--validate",), owner="kept"))
    add(Case("catalog motors CSV missing", "csv", ["catalog", "--motors-csv", "no.csv"],
             {}, needles=("no.csv",), owner="kept"))

    # ---- 13b: sizes, numerics, messages ----------------------------------------------------
    big = "1" + "0" * 400
    add(Case("run TOML integer too large for a float", "huge sizes", run,
             study(replace_study("nut_mass_g = 100", f"nut_mass_g = {big}")),
             needles=("transmission.nut_mass_g",), owner="13b"))
    add(Case("simulate design TOML integer too large", "huge sizes",
             ["simulate", "--design", "d.toml", "--duration-s", "0.05", "--out", "t.csv"],
             {"d.toml": DESIGN_TOML.replace("F_sat_N = 1350.0", f"F_sat_N = {big}")},
             needles=("plant.F_sat_N",), owner="13b"))
    add(Case("run --set k_s_count=1e23", "huge sizes", [*run, "--set", "spring.k_s_count=1e23"],
             study(), needles=("spring.k_s_count",), owner="13b"))
    add(Case("run k_s_count = 1e9", "huge sizes", run,
             study(replace_study("k_s_count = 3", "k_s_count = 1000000000")),
             needles=("spring.k_s_count",), owner="13b"))
    add(Case("run verify.substeps = 1e9", "huge sizes", run,
             study(STUDY + VERIFY + "substeps = 1000000000\n"), needles=("verify.substeps",),
             owner="13b"))
    add(Case("run controller delay_samples = 1e8", "huge sizes", run,
             study(STUDY + "[controller]\nsample_rate_hz = 1000\ndelay_samples = 100000000\n"),
             needles=("delay_samples",), owner="13b"))
    add(Case("simulate --substeps 1e9", "huge sizes",
             ["simulate", *SIM, "--substeps", "1000000000", "--out", "t.csv"], {},
             needles=("--substeps",), owner="13b"))
    add(Case("simulate --delay-samples 1e8", "huge sizes",
             ["simulate", *SIM, "--delay-samples", "100000000", "--out", "t.csv"], {},
             needles=("--delay-samples",), owner="13b"))
    add(Case("fit log with a 1e6 s gap", "huge sizes", ["fit", "log.csv", *FIT_K_S],
             {"log.csv": lambda p: p.write_text(step_log(1e6))}, needles=("log.csv",),
             owner="13b"))
    add(Case("fit --step-ms 1e-6", "huge sizes", ["fit", "log.csv", *FIT_K_S, "--step-ms",
                                                  "1e-6"], {"log.csv": step_log},
             needles=("--step-ms",), owner="13b"))
    add(Case("fit --scale F_l=1e308", "huge sizes",
             ["fit", "log.csv", *FIT_K_S, "--scale", "F_l=1e308"], {"log.csv": step_log},
             needles=("--scale",), owner="13b"))
    # Listing a finite (if absurd) catalog value is legitimate; `run` must refuse it (below).
    add(Case("catalog motors CSV cell 1e308", "huge sizes", ["catalog", "--motors-csv", "m.csv"],
             {"m.csv": MOTOR_HEADER + MOTOR_ROW.format(J="1e308")}, needles=("m.csv",),
             code=(0, 2), warn=False, owner="13b"))
    add(Case("run motors CSV cell 1e308", "huge sizes", run,
             study(replace_study('motors = ["kollmorgen-tbm-6025-a"]',
                                 'motors = ["test-motor"]\nmotors_csv = "m.csv"'),
                   ) | {"m.csv": MOTOR_HEADER + MOTOR_ROW.format(J="1e308")},
             needles=("m.csv",), owner="13b"))
    add(Case("evaluate m_m = 1e-160: right or flagged", "tiny m_m", [*ev, "--out", "m.csv"],
             {"c.csv": CANDIDATES + "1e-160,635,315000,9,0.002,1350,0.25\n"}, code=0,
             outputs=("m.csv",), check=_tiny_mass_row("m.csv", 2), owner="13b"))
    add(Case("simulate sine above Nyquist", "Nyquist",
             ["simulate", *SIM, "--scenario", "sine", "--amplitude-N", "100", "--frequency-hz",
              "600", "--out", "t.csv"], {}, code=(0, 2), needles=("--frequency-hz",),
             outputs=("t.csv",), owner="13b"))
    add(Case("simulate chirp above Nyquist", "Nyquist",
             ["simulate", *SIM, "--scenario", "chirp", "--amplitude-N", "100", "--f0-hz", "1",
              "--f1-hz", "700", "--out", "t.csv"], {}, code=(0, 2), needles=("--f1-hz",),
             outputs=("t.csv",), owner="13b"))
    add(Case("run zero feasible with [verify]", "zero feasible",
             [*run, "--out", "out"],
             study(replace_study("force_required_N = 300", "force_required_N = 3e7") + VERIFY),
             code=0, outputs=("out",), check=_summary_says("violations"), owner="13b"))
    add(Case("evaluate CSV with a UTF-8 BOM", "messages", [*ev, "--out", "m.csv"],
             {"c.csv": "\ufeff" + CANDIDATES}, code=(0, 2), needles=(),
             outputs=("m.csv",), check=_bom_named, owner="13b"))
    add(Case("evaluate float32 range", "messages",
             [*ev, "--out", "m.csv", "--precision", "float32"],
             {"c.csv": CANDIDATES.replace("315000", "1e39")}, code=0, outputs=("m.csv",),
             check=_csv_status("m.csv", "float32"), owner="13b"))
    add(Case("run --resume with a foreign .npz", "messages", [*run, "--out", "o", "--resume"],
             {**study(), "o.checkpoint.npz": _npz_without_header},
             needles=("not a sea-opt checkpoint",), owner="13b"))
    add(Case("simulate flag error is one line", "messages",
             ["simulate", "--sample-rate-hz", "abc", "--out", "t.csv"], {},
             needles=("--sample-rate-hz",), owner="13b"))
    add(Case("run --set into an omitted section", "messages",
             [*run, "--out", "o", "--set", "controller.sample_rate_hz=1000"],
             study(), code=0, outputs=("o",), owner="13b"))
    add(Case("run --set outputs.plots into a study without [outputs]", "messages",
             [*run, "--out", "o", "--set", "outputs.plots=false"],
             study(STUDY.replace("[outputs]\nplots = false\n", "")), code=0, outputs=("o",),
             owner="13b"))
    add(Case("evaluate --force-required 0 in one line", "messages",
             ["evaluate", "c.csv", "--out", "m.csv", "--force-required", "0", *EVAL[2:]],
             {"c.csv": CANDIDATES}, needles=("--force-required",), owner="13b"))
    return C


def _host() -> str:
    sys.path.insert(0, str(HERE))
    from sea_opt import output_paths

    return output_paths._HOST


def _tiny_mass_row(path: str, row: int):
    """Row `row` has m_m = 1e-160: its LFB must be the m_m -> 0 limit of eq 16 or be flagged.

    With W^2 = w^2 m_m / k_s negligible, eq 16 reads F_sat / sqrt(1 + (b_emf w / k_s)^2) >=
    F_req with b_emf = b_m + F_sat / V_sat, so w = k_s sqrt((F_sat/F_req)^2 - 1) / b_emf."""
    import csv
    import math

    def check(work: Path, err: str) -> str | None:
        with open(work / path, newline="", encoding="utf-8") as fh:
            r = list(csv.DictReader(fh))[row]
        if r["status"] != "ok":
            return None
        f_req = float(EVAL[1])
        m = {k: float(r[k]) for k in ("k_s", "b_m", "F_sat", "V_sat")}
        exact_hz = (m["k_s"] * math.sqrt((m["F_sat"] / f_req) ** 2 - 1)
                    / (m["b_m"] + m["F_sat"] / m["V_sat"]) / (2 * math.pi))
        got = float(r["lfb_hz"]) if r["lfb_hz"] else math.nan
        # 1e-6: the closed forms agree with oracles to 1e-6 in float64 (README)
        if not abs(got - exact_hz) <= 1e-6 * exact_hz:
            return f"row {row + 2}: status ok with lfb_hz={got}, exact {exact_hz:.6g} Hz"
        return None
    return check


def _bom_named(work: Path, err: str) -> str | None:
    if (work / "m.csv").exists():
        head = (work / "m.csv").read_text(encoding="utf-8").splitlines()[0]
        return "the BOM reached the output header" if head.startswith("\ufeff") else None
    return None if "BOM" in err else "refused without naming the BOM"


def _npz_without_header(p: Path) -> None:
    import numpy as np

    with open(p, "wb") as fh:
        np.savez(fh, a=np.arange(3))


# ---- processes: the worker and the cases that need a process of their own ----------------

def process_cases(work_root: Path) -> list[tuple[str, str, str, str | None]]:
    """(name, group, owner, failure or None) of the cases that run as their own process."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    py = [sys.executable, "-m", "sea_opt.cli"]
    out = []

    def timed(name: str, argv: list[str], limit_s: float) -> None:
        t0 = time.perf_counter()
        p = subprocess.run([*py, *argv], env=env, capture_output=True, text=True, cwd=work_root)
        dt = time.perf_counter() - t0
        why = None
        if p.returncode != 0 or "Traceback" in p.stderr:
            why = f"exit {p.returncode}: {p.stderr.strip()[-200:]}"
        elif dt > limit_s:
            why = f"took {dt:.2f} s (limit {limit_s} s)"
        out.append((name, "startup", "13b", why))

    timed("sea-opt --help answers fast", ["--help"], 1.0)
    timed("sea-opt catalog answers fast", ["catalog"], 1.0)
    p = subprocess.run(" ".join([*py, "catalog", "--sources"]) + " | head -1", shell=True,
                       env=env, capture_output=True, text=True, cwd=work_root)
    why = None if "Traceback" not in p.stderr and "Error" not in p.stderr else \
        p.stderr.strip().splitlines()[-1]
    out.append(("catalog --sources | head -1", "messages", "13b", why))

    # SIGINT mid-sweep: the message says a checkpoint was written and how to resume.
    case = work_root / "sigint"
    case.mkdir()
    (case / "study.toml").write_text(STUDY.replace("k_s_count = 3", "k_s_count = 20000"))
    proc = subprocess.Popen([*py, "run", "study.toml", "--out", "o", "--set",
                             "outputs.checkpoint_interval_s=0", "--set",
                             "outputs.chunk_size=500"], env=env, cwd=case,
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + 120
    while not (case / "o.checkpoint.npz").exists() and proc.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=120)[1]
    why = None
    if "Traceback" in err:
        why = "traceback after SIGINT"
    elif "--resume" not in err or "checkpoint" not in err:
        why = f"message does not say how to resume: {err.strip()[-200:]!r}"
    out.append(("SIGINT mid-sweep says how to resume", "messages", "13b", why))
    return out


def worker() -> None:
    """Read cases (JSON lines: argv, cwd) on stdin; answer (code, stdout, stderr) lines."""
    import contextlib
    import io
    import resource
    import traceback
    import warnings

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
    sys.path.insert(0, str(ROOT))
    from sea_opt.cli import main

    warnings.simplefilter("always", RuntimeWarning)
    reply = sys.stdout
    for line in sys.stdin:
        job = json.loads(line)
        os.chdir(job["cwd"])
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(job["argv"])
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except BaseException:  # noqa: BLE001 - a traceback is what the case reports
                traceback.print_exc()
                code = 1
        reply.write(json.dumps({"code": code, "stdout": out.getvalue()[-4000:],
                                "stderr": err.getvalue()[-4000:]}) + "\n")
        reply.flush()


class Worker:
    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep +
                   os.environ.get("PYTHONPATH", ""), SEA_OPT_FAULT_ROOT=str(ROOT))
        self.proc = subprocess.Popen([sys.executable, __file__, "--worker"], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True, bufsize=1)

    def run(self, argv: list[str], cwd: Path, limit_s: float) -> dict:
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        self.proc.stdin.write(json.dumps({"argv": argv, "cwd": str(cwd)}) + "\n")
        self.proc.stdin.flush()
        import selectors

        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        if not sel.select(limit_s):
            self.stop()
            return {"code": None, "stdout": "", "stderr": f"timed out after {limit_s:.0f} s"}
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait()
            self.proc = None
            return {"code": None, "stdout": "", "stderr": f"worker died (status {rc})"}
        return json.loads(line)

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


def snapshot(root: Path) -> dict[str, object]:
    out: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            p = Path(dirpath) / name
            out[str(p.relative_to(root))] = ("link", os.readlink(p)) if p.is_symlink() \
                else "dir"
        for name in filenames:
            p = Path(dirpath) / name
            key = str(p.relative_to(root))
            if p.is_symlink():
                out[key] = ("link", os.readlink(p))
            elif p.is_file():
                out[key] = p.read_bytes()
            else:
                out[key] = ("special", os.lstat(p).st_mode)
    return out


def lay_out(case: Case, box: Path) -> tuple[Path, list[str]]:
    """The case's sandbox: box/work (cwd) with its files, a user's file, another study's
    results, and box/outside/victim (a user's folder an absolute path may aim at)."""
    work = box / "work"
    work.mkdir(parents=True)
    (box / "outside" / "victim").mkdir(parents=True)
    (box / "outside" / "victim" / "thesis.pdf").write_text("a user's thesis\n")
    (work / "user-notes.txt").write_text("a user's notes\n")
    (work / "results" / "other-study").mkdir(parents=True)
    (work / "results" / "other-study" / "pareto.csv").write_text("another study\n")
    for rel, content in case.files.items():
        p = work / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            if content is step_log:
                p.write_text(step_log())
            else:
                content(p)
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content.replace("@ABS@", str(box / "outside")), encoding="utf-8")
    argv = [a.replace("@ABS@", str(box / "outside")).replace("@WORK@", str(work))
            for a in case.argv]
    return work, argv


def judge(case: Case, work: Path, box: Path, before: dict, result: dict) -> str | None:
    code, err = result["code"], result["stderr"]
    allowed = case.code if isinstance(case.code, tuple) else (case.code,)
    if code is None:
        return err
    if "Traceback" in err:
        return "traceback: " + err.strip().splitlines()[-1]
    if code not in allowed:
        return f"exit {code}, expected {'/'.join(map(str, allowed))}: {err.strip()[-300:]!r}"
    for bad in ("RuntimeWarning", "np.float64(", "np.float32("):
        if bad in err or bad in result["stdout"]:
            return f"{bad} reached the user: {err.strip()[-200:]!r}"
    if code == 2:
        lines = err.strip().splitlines()
        if len(lines) > 2:
            return f"{len(lines)} lines of error output (expected one message)"
        for needle in case.needles:
            if needle not in err:
                return f"message does not name {needle!r}: {err.strip()!r}"
    elif code == 0 and isinstance(case.code, tuple) and case.warn:
        for needle in case.needles:  # a warning must name the flag too
            if needle not in err:
                return f"accepted without a warning naming {needle!r}"
    after = snapshot(box)
    written = tuple(f"work/{o}" for o in (*case.outputs, *case.removes)) if code == 0 else ()
    changed = [k for k in before if after.get(k) != before[k]
               and not any(k == w or k.startswith(w + "/") for w in written)]
    if changed:
        return f"changed or removed: {changed[:4]}"
    new = [k for k in after if k not in before
           and not any(k == w or k.startswith(w + "/") for w in written)]
    if code != 0 and new:
        return f"wrote despite the refusal: {new[:4]}"
    stray = [k for k in after if k not in before and not k.startswith("work/")]
    if stray:
        return f"wrote outside the work folder: {stray[:4]}"
    if code == 0:
        left = [r for r in case.removes if os.path.lexists(work / r)]
        if left:
            return f"left behind: {left}"
        if case.check is not None:
            return case.check(work, err)
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-k", default="", help="run only cases whose name holds this text")
    ap.add_argument("--no-process-cases", action="store_true",
                    help="skip the cases that need their own process (start-up, SIGINT)")
    ap.add_argument("--root", type=Path, default=None,
                    help="the sea-opt checkout to test (default: the one holding this script)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.root is not None:
        global ROOT
        ROOT = args.root.resolve()
    if args.worker:
        worker()
        return 0
    chosen = [c for c in cases() if args.k in c.name]
    results: list[tuple[str, str, str, str | None]] = []
    t0 = time.perf_counter()
    w = Worker()
    with tempfile.TemporaryDirectory(prefix="sea-opt-faults-") as tmp:
        try:
            for i, case in enumerate(chosen):
                box = Path(tmp) / f"case{i:03d}"
                work, argv = lay_out(case, box)
                before = snapshot(box)
                result = w.run(argv, work, TIME_LIMIT_S)
                why = judge(case, work, box, before, result)
                results.append((case.name, case.group, case.owner, why))
                print(f"{'ok  ' if why is None else 'FAIL'} [{case.group}] {case.name}"
                      + ("" if why is None else f": {why}"), flush=True)
                shutil.rmtree(box, ignore_errors=True)
        finally:
            w.stop()
        if not args.no_process_cases and not args.k:
            for name, group, owner, why in process_cases(Path(tmp)):
                results.append((name, group, owner, why))
                print(f"{'ok  ' if why is None else 'FAIL'} [{group}] {name}"
                      + ("" if why is None else f": {why}"), flush=True)
    failed = [r for r in results if r[3] is not None]
    print(f"\n{len(results) - len(failed)} handled, {len(failed)} failed, of {len(results)} "
          f"cases ({time.perf_counter() - t0:.0f} s)")
    for owner in sorted({r[2] for r in results}):
        mine = [r for r in results if r[2] == owner]
        bad = [r for r in mine if r[3] is not None]
        print(f"  {owner}: {len(mine) - len(bad)} handled, {len(bad)} failed")
    if failed:
        print("failures:")
        for name, group, owner, why in failed:
            print(f"  [{owner}/{group}] {name}: {why}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
