"""The sweep sharded over 4 CPU host devices: the same front, bit for bit, and the same counts.

The 4-device run needs XLA_FLAGS set before jax starts, so it runs in a child process; the
one-device reference runs here (the test process has one device). The child also runs the
sweep on one of its devices and compares every output array bitwise in the same process.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import pytest

from sea_opt.cli import main

from .test_study_config import BASE

ROOT = Path(__file__).resolve().parent.parent

STUDY = (BASE.replace('motors = ["kollmorgen-tbm-6025-a"]', 'motors = "all"')
         .replace("k_s_count = 8", "k_s_count = 300")
         .replace('names = ["actuator_mass", "large_force_bandwidth"]',
                  'names = ["actuator_mass", "large_force_bandwidth", "impedance_max"]'))
"""20 motors x 2 leads x 300 k_s x 2 gain targets = 24 000 candidates, a front of hundreds."""

CHUNK = "outputs.chunk_size=1001"
"""Not a multiple of 4: the 4-device chunk is rounded up to 1004, so the chunk boundaries
(and the order fronts are merged in) differ from the one-device run's as well."""

CHILD = textwrap.dedent("""
    import hashlib, json, sys
    from pathlib import Path
    import jax
    jax.config.update("jax_enable_x64", True)
    from sea_opt import sweep
    from sea_opt.study import setup as study_setup
    from sea_opt.cli import main
    from sea_opt.study import load_config
    study, out, chunk = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
    code = main(["run", str(study), "--out", out, "--quiet", "--set", chunk])
    s = study_setup.setup(load_config(study, [chunk]), study)
    def digest(r):
        h = hashlib.sha256()
        for a in (r.front_index, r.front_f, r.sample_index, r.sample_f, r.sample_feasible):
            h.update(a.tobytes())
        h.update(json.dumps([r.n, r.n_valid, r.n_feasible, r.violations,
                             r.sole_violations]).encode())
        return h.hexdigest()
    every = sweep.run_sweep(s)
    one = sweep.run_sweep(s, devices=jax.devices()[:1])
    print(json.dumps({"code": code, "devices": jax.device_count(),
                      "sharded_devices": every.devices, "digest_all": digest(every),
                      "digest_one": digest(one)}))
""")


def run_child(study: Path, out: Path) -> dict:
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run([sys.executable, "-c", CHILD, str(study), str(out), CHUNK], env=env,
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("extra", ["", "[controller]\nsample_rate_hz = 500\n"],
                         ids=["closed-form", "sampled-loop"])
def test_four_devices_give_the_one_device_front_bit_for_bit(tmp_path, extra):
    if jax.device_count() != 1:
        pytest.skip("the one-device reference needs a one-device test process")
    study = tmp_path / "study.toml"
    study.write_text(STUDY + extra)
    child = run_child(study, tmp_path / "four")
    assert child["code"] == 0 and child["devices"] == child["sharded_devices"] == 4
    # Same process, 4 devices vs 1: every output array identical (exact: the kernel is
    # elementwise along the batch, so splitting the batch must not change a bit).
    assert child["digest_all"] == child["digest_one"]
    assert main(["run", str(study), "--out", str(tmp_path / "one"), "--quiet",
                 "--set", CHUNK]) == 0
    four = (tmp_path / "four" / "pareto.csv").read_bytes()
    one = (tmp_path / "one" / "pareto.csv").read_bytes()
    assert four == one and one.count(b"\n") > 10
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("four", "one"))
    assert a["devices"] == 4 and b["devices"] == 1
    for k in ("candidates", "valid", "feasible", "violations", "sole_violations", "front_size",
              "hypervolume"):
        assert a[k] == b[k], k
