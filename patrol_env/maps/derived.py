"""Tables of per-map data derived from patrolling_sim's occupancy images (passage widths, wall
segments, edge plans), shipped as package data so that a plain install has them without the
images: each is read once, and an entry belongs to a graph read from a file of the same name
and the same bytes (SHA-256 of the ``.graph`` file)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class DerivedTable:
    """One shipped JSON table ``{"provenance": ..., "maps": {name: entry}}`` (an empty one
    when the file is absent), read on first use."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._data: dict | None = None

    @property
    def maps(self) -> dict[str, dict]:
        if self._data is None:
            self._data = json.loads(self.path.read_text()) if self.path.is_file() else {}
        return self._data.get("maps", {})

    def entry(self, graph_path: Path) -> dict | None:
        """The entry of the map stored at ``graph_path`` (same file name and same bytes), or
        None (another map, an edited copy, or a file that cannot be read)."""
        path = Path(graph_path)
        entry = self.maps.get(path.stem)
        if entry is None:
            return None
        try:
            digest = sha256(path)
        except OSError:
            return None
        return entry if entry["graph_sha256"] == digest else None


def build_entries(
    map_dir: Path,
    image_of: Callable[[Path], tuple[Path, Path] | None],
    make: Callable[[Path, tuple[Path, Path]], dict[str, Any]],
    names: list[str] | None = None,
) -> dict[str, dict]:
    """The entry of every map in ``map_dir`` that has an occupancy image (or of those in
    ``names``): ``make(graph_path, (image, yaml))`` and the two files' hashes."""
    maps = {}
    for gp in sorted(Path(map_dir).glob("*.graph")):
        found = image_of(gp)
        if found is None or (names and gp.stem not in names):
            continue
        maps[gp.stem] = {
            "graph_sha256": sha256(gp),
            "image_sha256": sha256(found[0]),
            **make(gp, found),
        }
    return maps
