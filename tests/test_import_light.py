"""``import patrol_env`` loads no heavy module it does not need (they load where used)."""

from __future__ import annotations

import subprocess
import sys


def test_import_patrol_env_skips_heavy_modules():
    code = (
        "import sys, patrol_env\n"
        "heavy = ('scipy', 'networkx', 'pandas', 'matplotlib', 'torch')\n"
        "print(','.join(m for m in heavy if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == ""


def test_networkx_graphs_still_resolve():
    import networkx as nx

    import patrol_env

    g = nx.path_graph(3)
    for v in g.nodes:
        g.nodes[v]["pos"] = (float(v), 0.0)
    env = patrol_env.make(g, n_robots=1)
    assert env.unwrapped.graph.n_vertices == 3
