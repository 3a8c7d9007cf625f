"""The files a training run writes beside its checkpoints: JSON-lines logs and the resolved config."""

from __future__ import annotations

import json
from pathlib import Path

from occflow_data.atomic import write_text_atomic


class JsonlLog:
    """Append-only JSON-lines log (rank 0 only)."""

    def __init__(self, path: Path, enabled: bool):
        self.path, self.enabled = path, enabled

    def write(self, record: dict) -> None:
        if self.enabled:
            with open(self.path, "a") as f:
                f.write(json.dumps(record) + "\n")


def write_json(path: Path, obj: dict) -> None:
    """Replace `path` with `obj` as indented JSON, atomically."""
    write_text_atomic(path, json.dumps(obj, indent=2, default=str))
