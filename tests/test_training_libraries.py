"""Every snippet of docs/training-libraries.md runs as it is, read from the page (so the page
cannot drift from what works).  A snippet whose library is not installed is skipped with the
extra to install; CI runs the RLlib and AgileRL snippets in their own venvs (.ci/run)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "training-libraries.md"
#: snippet name -> (module it needs, the extra that installs it, what its output starts with)
NEEDS = {
    "rllib": ("ray.rllib", "rllib", "1 "),
    "agilerl-ippo": ("agilerl", "agilerl", "IPPO fitness"),
    "agilerl-maddpg": ("agilerl", "agilerl", "MADDPG fitness"),
    "torchrl": ("torchrl", "marl", "torch.Size([2, 50])"),
    "sb3": ("sb3_contrib", "rl", "decisions 512"),
}


def snippets() -> dict[str, str]:
    text = PAGE.read_text()
    found = re.findall(r"<!-- test: ([\w-]+) -->\n```python\n(.*?)```", text, flags=re.S)
    return dict(found)


def test_every_snippet_is_known():
    assert set(snippets()) == set(NEEDS)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NEEDS))
def test_snippet_runs(name, tmp_path):
    module, extra, expect = NEEDS[name]
    if importlib.util.find_spec(module.split(".")[0]) is None:
        pytest.skip(f"needs the {extra} extra: pip install 'patrol_env[{extra}]'")
    path = tmp_path / f"snippet_{name.replace('-', '_')}.py"  # not a module name
    path.write_text(snippets()[name])
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    out = subprocess.run(
        [sys.executable, str(path)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith(expect)]
    assert lines, out.stdout[-2000:]
