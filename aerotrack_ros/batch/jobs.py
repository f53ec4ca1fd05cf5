"""One replay run of a batch: its inputs, its outputs, and the ``.done`` manifest that makes it resumable.

A job writes ``OUT/NAME.mcap`` and ``OUT/NAME.json`` exactly as ``aerotrack-replay BAG --output
OUT/NAME.mcap --ytvis OUT/NAME.json ...`` would (it *is* that call), the replay's own output in
``OUT/NAME.log``, and last ``OUT/NAME.done``: a small JSON manifest with the exit code, the
one-line reason and the output sizes. A job whose manifest says exit code 0, whose signature (input,
replay arguments, parameters file contents) is unchanged and whose outputs still have the recorded
sizes is complete and skipped on the next run.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

MANIFEST_VERSION = 1


def input_key(path: str | Path) -> str:
    """Identity of an input for resuming: sizes and modification times (a directory: of all its files)."""
    p = Path(path)
    if p.is_file():
        st = p.stat()
        return f"{st.st_size}:{st.st_mtime_ns}"
    if p.is_dir():
        h = hashlib.sha256()
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            st = f.stat()
            h.update(f"{f.relative_to(p)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        return "dir:" + h.hexdigest()[:32]
    return "missing"


def file_digest(path: str | Path | None) -> str:
    """sha256 of a (small) file such as a parameters file; '' for None."""
    if path is None:
        return ""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class ReplayJob:
    """``aerotrack-replay BAG --output OUT/NAME.mcap --ytvis OUT/NAME.json --no-progress *replay_args``."""

    name: str
    bag: str
    out_dir: str
    replay_args: tuple[str, ...] = ()
    key: str = ""  # what identifies the input's content and the parameters (see input_key)

    def path(self, suffix: str) -> Path:
        return Path(self.out_dir) / f"{self.name}{suffix}"

    @property
    def mcap(self) -> Path:
        return self.path(".mcap")

    @property
    def json(self) -> Path:
        return self.path(".json")

    @property
    def log(self) -> Path:
        return self.path(".log")

    @property
    def done(self) -> Path:
        return self.path(".done")

    def argv(self) -> list[str]:
        return [self.bag, "--output", str(self.mcap), "--ytvis", str(self.json), "--no-progress",
                *self.replay_args]

    def signature(self) -> dict:
        return {"bag": self.bag, "key": self.key, "replay_args": list(self.replay_args)}


@dataclass
class JobResult:
    """What became of one job; ``exit_code`` is the replay's (-1: the Ray task itself failed)."""

    name: str
    bag: str
    exit_code: int
    reason: str = ""
    seconds: float = 0.0
    skipped: bool = False  # complete from an earlier run
    outputs: dict[str, int] = field(default_factory=dict)  # output file → size in bytes

    @property
    def ok(self) -> bool:
        return self.exit_code == 0


def write_manifest(job: ReplayJob, result: JobResult) -> None:
    """Write ``NAME.done`` atomically (temporary file, then rename): the last thing a job does."""
    doc = {"version": MANIFEST_VERSION, "signature": job.signature(), **asdict(result)}
    doc.pop("skipped")
    tmp = job.done.with_name(job.done.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1), encoding="utf-8")
    os.replace(tmp, job.done)


def completed(job: ReplayJob) -> JobResult | None:
    """The earlier successful result of this exact job if its outputs are intact, else None."""
    try:
        doc = json.loads(job.done.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("version") != MANIFEST_VERSION or doc.get("exit_code") != 0:
        return None
    if doc.get("signature") != job.signature():
        return None
    outputs = doc.get("outputs")
    if not isinstance(outputs, dict) or set(outputs) != {job.mcap.name, job.json.name}:
        return None
    for name, size in outputs.items():
        p = Path(job.out_dir) / name
        if not p.is_file() or p.stat().st_size != size:
            return None
    return JobResult(job.name, job.bag, 0, "", float(doc.get("seconds", 0.0)), True, dict(outputs))
