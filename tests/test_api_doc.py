"""docs/api.md is a program: its Python blocks, run in order, must work as written; and the
public API is what sea_opt.__all__ says."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_api_doc_runs(tmp_path):
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    script = tmp_path / "api_example.py"
    script.write_text("\n".join(blocks))
    # A fresh interpreter: the example sets x64 itself, as a user's script would.
    done = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "feasible:" in done.stdout and "tiny: " in done.stdout


def test_public_names_resolve_and_import_is_light():
    code = ("import sys, sea_opt; assert 'jax' not in sys.modules; "
            "[getattr(sea_opt, n) for n in sea_opt.__all__]; print(len(sea_opt.__all__))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert int(done.stdout) == len(set(__import__("sea_opt").__all__))
