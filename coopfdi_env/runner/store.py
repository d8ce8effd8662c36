"""``runs.jsonl``: every run's record, appended as it finishes, so an interrupted campaign loses nothing.

Line 1 is a header, ``{"type": "header", "version": 1, "fingerprint": {...}}`` (the config the
records depend on, :meth:`ReproduceConfig.fingerprint`); every other line is one record,
``{"type": "run", "key": "<campaign>/<plant>/<variant>/<index>", ...}``. A last line cut short by
an interruption is dropped (and cut from the file) on resume.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["RunStore", "StoreError"]

VERSION = 1


class StoreError(ValueError):
    """runs.jsonl cannot be used (unreadable, or written for another config)."""


class RunStore:
    """Append-only record file; ``records`` holds what it already had (by key)."""

    def __init__(self, path: Path, fingerprint: dict, resume: bool):
        self.path = Path(path)
        self.records: dict[str, dict] = {}
        header = {"type": "header", "version": VERSION, "fingerprint": fingerprint}
        if resume and self.path.exists():
            self._load(fingerprint)
            self._file = open(self.path, "a", encoding="utf-8")
        else:
            self._file = open(self.path, "w", encoding="utf-8")
            self._write(header)

    def _load(self, fingerprint: dict) -> None:
        try:
            raw = self.path.read_bytes()
        except OSError as err:
            raise StoreError(f"--resume: cannot read {self.path} ({err.strerror or err})") from None
        good = 0  # bytes up to the end of the last complete, parsable line
        header = None
        for line in raw.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break
            try:
                obj = json.loads(line)
            except ValueError:
                break
            if header is None:
                if not isinstance(obj, dict) or obj.get("type") != "header":
                    raise StoreError(f"--resume: {self.path} does not start with a coopfdi runs.jsonl header")
                header = obj
                if obj.get("version") != VERSION or obj.get("fingerprint") != fingerprint:
                    raise StoreError(
                        f"--resume: {self.path} was written by a run with another configuration; "
                        "resume with the same options (only --runs, --workers, --backend may change), "
                        "or drop --resume to start over"
                    )
            elif isinstance(obj, dict) and obj.get("type") == "run" and "key" in obj:
                self.records.setdefault(obj["key"], obj)
            good += len(line)
        if header is None:  # empty or cut before the header was complete: start afresh
            self.path.write_text(json.dumps({"type": "header", "version": VERSION, "fingerprint": fingerprint}) + "\n")
            return
        if good < len(raw):
            with open(self.path, "r+b") as f:
                f.truncate(good)

    def _write(self, obj: dict) -> None:
        self._file.write(json.dumps(obj, separators=(",", ":")) + "\n")

    def add(self, records: list[dict]) -> None:
        """Append ``records`` and flush them to disk."""
        for rec in records:
            self._write({"type": "run", **rec})
            self.records.setdefault(rec["key"], {"type": "run", **rec})
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()
