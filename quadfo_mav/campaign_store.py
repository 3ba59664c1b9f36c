"""The on-disk record of a campaign: what it is (``campaign.json``) and every flight finished (``results.jsonl``).

A campaign streams its results: each finished shard of flights is appended to ``results.jsonl`` as one JSON
object per line (one flight = one run × controller), written in one ``write``, flushed and fsync'ed, so that
a campaign killed at any moment (Ctrl-C, SIGTERM, SIGKILL, a lost machine) keeps every flight whose line is
complete. ``campaign.json`` (the manifest) is written first and holds everything the results depend on:
the resolved experiment (every configuration value used), the number of runs, the varied parameters and
the engine, and the command that resumes the campaign.

Opening a directory that already holds a campaign:

- same manifest: the finished flights are loaded and only the others run (resume);
- a different manifest: :class:`~quadfo_mav.config.ConfigError` naming what differs (never mixed results);
- a last line cut short by a kill (no newline, or not JSON) is dropped and the file truncated to the last
  complete line before anything is appended; a damaged line before the last is an error;
- a flight that is recorded twice counts once (the first record).

How the campaign was executed (workers, Dask scheduler, shard size) is not part of the manifest: it does
not change the results, so a campaign started on a cluster can be resumed on one machine and vice versa.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from .config import ConfigError

SCHEMA = "quadfo-mav/campaign/1"
MANIFEST = "campaign.json"
RESULTS = "results.jsonl"


def _differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Leaf paths where two JSON documents differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in list(a) + [k for k in b if k not in a]:
            p = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                out.append(f"{p}: {json.dumps(b.get(k))} here, {json.dumps(a.get(k))} in the directory")
            else:
                out.extend(_differences(a[k], b[k], p))
        return out
    if a != b:
        return [f"{path}: {json.dumps(b)} here, {json.dumps(a)} in the directory"]
    return []


def _key(run: int, controller: str) -> tuple[int, str]:
    return int(run), str(controller)


class CampaignStore:
    """``campaign.json`` + ``results.jsonl`` of one campaign directory (see the module doc)."""

    def __init__(self, out: Path, campaign: Mapping[str, Any], command: list[str]):
        self.out = Path(out)
        self.campaign = json.loads(json.dumps(campaign))  # as it reads back from the file
        self.command = command
        self.results_path = self.out / RESULTS
        self.manifest_path = self.out / MANIFEST
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self.dropped_partial_line = False
        self._fh = None

    # -- opening -----------------------------------------------------------------------------------
    def open(self) -> "CampaignStore":
        """Create the directory and manifest, or check the existing manifest and load the finished flights."""
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"--out {str(self.out)!r}: cannot create the campaign directory: {e.strerror}") from None
        if self.manifest_path.exists():
            self._check_manifest()
            self._load()
        else:
            if self.results_path.exists():
                raise ConfigError(f"{self.results_path} exists without {MANIFEST}: it is not a campaign this "
                                  "version can resume; use another --out")
            doc = {"schema": SCHEMA, "command": self.command, "campaign": self.campaign}
            tmp = self.manifest_path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
            os.replace(tmp, self.manifest_path)
        self._fh = open(self.results_path, "a", encoding="utf-8")
        return self

    def _check_manifest(self) -> None:
        try:
            doc = json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise ConfigError(f"{self.manifest_path}: cannot read the campaign manifest ({e}); use another --out") from None
        if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
            raise ConfigError(f"{self.manifest_path}: not a {SCHEMA} manifest; use another --out")
        diff = _differences(doc.get("campaign"), self.campaign)
        if diff:
            more = f" (and {len(diff) - 3} more)" if len(diff) > 3 else ""
            raise ConfigError(f"--out {str(self.out)!r} holds a campaign with different arguments: "
                              + "; ".join(diff[:3]) + more
                              + ". Resume it with its own arguments (campaign.json 'command') or use another --out")

    def _load(self) -> None:
        if not self.results_path.exists():
            return
        data = self.results_path.read_bytes()
        good = 0  # byte offset after the last complete, valid line
        lines = data.split(b"\n")
        for i, line in enumerate(lines):
            last = i == len(lines) - 1
            if last and not line:
                break  # the file ends with a newline
            try:
                if last:
                    raise ValueError("no newline: cut short")
                row = json.loads(line)
                key = _key(row["run"], row["controller"])
            except (ValueError, KeyError, TypeError):
                if last:  # the line a kill interrupted: drop it
                    self.dropped_partial_line = True
                    break
                raise ConfigError(f"{self.results_path}: line {i + 1} is damaged (not a result record); the file is "
                                  "append-only, so this is not a cut-short last line: check the disk, or use another "
                                  "--out") from None
            self.rows.setdefault(key, row)
            good += len(line) + 1
        if good < len(data):
            with open(self.results_path, "r+b") as fh:
                fh.truncate(good)

    # -- appending ---------------------------------------------------------------------------------
    def append(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Record finished flights (one write, flushed and fsync'ed); returns how many were new."""
        assert self._fh is not None, "open() first"
        new = []
        for r in rows:
            key = _key(r["run"], r["controller"])
            if key in self.rows:
                continue
            row = json.loads(json.dumps(r))  # exactly what a resumed campaign reads back
            self.rows[key] = row
            new.append(json.dumps(row, separators=(",", ":")))
        if new:
            self._fh.write("\n".join(new) + "\n")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        return len(new)

    def done(self) -> set[tuple[int, str]]:
        return set(self.rows)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "CampaignStore":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
