"""Every file a command of this package writes goes through here: one policy, so nothing is lost.

- An output that is, contains, lies inside, or resolves (symlinks, hard links) to an input is
  refused before anything is opened; two outputs that are the same path too.
- An existing output *file* may be replaced. An existing *folder* only when it is a bag this
  project wrote (a rosbag2 directory whose ``metadata.yaml`` carries the ``aerotrack_ros`` mark in
  its ``custom_data`` and that holds nothing but its own files) or an empty folder — as
  ``ros2 bag record`` refuses an existing folder; a ``--force`` may replace only such a bag.
- Every output's directory must be writable (checked up front, so a run never fails at the end).
- Each output is written under a hidden temporary name beside its final name and renamed into
  place only when it is complete: a crash or an error leaves the previous output untouched (a killed
  run leaves at most a hidden ``.NAME.aerotrack-tmp-PID`` folder, removed by the next run).

``aerotrack-record`` is the one writer that writes in place (a killed recorder must leave a readable
partial bag): it refuses an existing output instead (:func:`check_outputs` with ``exists_hint``).
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

TMP_TAG = ".aerotrack-tmp-"
MARK_KEY = "aerotrack_ros"  # rosbag2 metadata.yaml custom_data key: "this project wrote this bag"


class OutputError(ValueError):
    """An output path that cannot be used (refused before anything is written)."""


def _inside(a: Path, b: Path) -> bool:
    """``a`` equals ``b`` or lies inside it."""
    return a == b or b in a.parents


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)  # a hard link (or a bind mount) of the input
    except OSError:
        return False


def is_own_bag(path: str | Path) -> bool:
    """A rosbag2 directory written by this project (its mark in metadata.yaml) holding only its own files."""
    import yaml

    p = Path(path)
    try:
        info = yaml.safe_load((p / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        if MARK_KEY not in (info.get("custom_data") or {}):
            return False
        own = {"metadata.yaml", *(str(f) for f in info.get("relative_file_paths") or [])}
        return all(c.name in own and c.is_file() and not c.is_symlink() for c in p.iterdir())
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError, AttributeError):
        return False


def _replaceable_dir(path: Path) -> bool:
    try:
        return not any(path.iterdir()) or is_own_bag(path)
    except OSError:
        return False


def check_outputs(inputs: Sequence[str | Path], outputs: Mapping[str, str | Path], dir_outputs: Sequence[str] = (),
                  *, folders: Sequence[str] = (), exists_hint: str = "") -> None:
    """Refuse outputs that touch an input, repeat, would replace a folder that is not our bag, or cannot be written.

    ``outputs``: option name → path. ``dir_outputs``: options whose output is a bag directory (rosbag2).
    ``folders``: options naming a folder that *holds* outputs (it may exist; files in it are checked by
    the caller as outputs of their own). ``exists_hint``: refuse any existing output, e.g. "pass --force
    to replace it" (a folder even then only when it is our bag).
    """
    ins = [(Path(p), Path(os.path.realpath(p))) for p in inputs]
    seen: dict[Path, str] = {}
    for opt, given in outputs.items():
        path = Path(given)
        out = Path(os.path.realpath(path))
        for raw, inp in ins:
            if _inside(out, inp) or _inside(inp, out) or _same_file(out, inp):
                what = "lies inside" if out != inp and _inside(out, inp) else \
                       "contains" if out != inp and _inside(inp, out) else "is"
                raise OutputError(f"{opt} {str(path)!r} {what} the input {str(raw)!r}; refusing to overwrite input")
        if out in seen:
            raise OutputError(f"{opt} and {seen[out]} are the same file {str(path)!r}")
        seen[out] = opt
        if out.exists() and opt not in folders:
            if out.is_dir() and opt not in dir_outputs:
                raise OutputError(f"{opt} {str(path)!r} exists and is a directory")
            if not out.is_dir() and opt in dir_outputs:
                raise OutputError(f"{opt} {str(path)!r} exists and is a file")
            if out.is_dir() and not _replaceable_dir(out):
                raise OutputError(f"{opt} {str(path)!r} is a folder that is not a bag written by aerotrack_ros; "
                                  "refusing to replace it (remove it yourself or choose another name)")
            if exists_hint:
                raise OutputError(f"{opt} {str(path)!r} exists; {exists_hint}")
        elif out.exists() and not out.is_dir():
            raise OutputError(f"{opt} {str(path)!r} exists and is a file, not a folder")
        parent = out if opt in folders and out.is_dir() else out.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{opt} {str(path)!r}: directory {str(parent)!r} is not writable")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


@dataclass
class AtomicPath:
    """Write ``final`` as ``.NAME.aerotrack-tmp-PID/NAME`` beside it; :meth:`commit` renames it into place
    (a rosbag2 directory too: the old one — only our own bag or an empty folder — is swapped out, then
    removed), :meth:`discard` removes it."""

    final: Path
    tmp: Path = field(init=False)

    def __post_init__(self) -> None:
        self.final = Path(self.final)
        parent = self.final.parent
        parent.mkdir(parents=True, exist_ok=True)
        for stale in parent.glob(f".{self.final.name}{TMP_TAG}*"):  # left by a killed run
            pid = stale.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _alive(int(pid)):
                remove(stale)
        self._root = parent / f".{self.final.name}{TMP_TAG}{os.getpid()}"
        remove(self._root)
        self._root.mkdir()
        self.tmp = self._root / self.final.name

    def commit(self) -> None:
        if self.final.is_dir() and not self.final.is_symlink():  # swap the old directory out first
            if not _replaceable_dir(self.final):
                self.discard()
                raise OutputError(f"{str(self.final)!r} is a folder that is not a bag written by aerotrack_ros; "
                                  "refusing to replace it")
            os.replace(self.final, self._root / (self.final.name + ".old"))
        os.replace(self.tmp, self.final)
        remove(self._root)

    def discard(self) -> None:
        remove(self._root)


@contextmanager
def atomic(final: str | Path) -> Iterator[Path]:
    """``with atomic(path) as tmp:`` write ``tmp``; it becomes ``path`` when the block ends without an error."""
    a = AtomicPath(Path(final))
    try:
        yield a.tmp
    except BaseException:
        a.discard()
        raise
    a.commit()


def write_text(final: str | Path, text: str) -> None:
    """Write a text file atomically (the old file stays as it was if writing fails, e.g. a full disk)."""
    with atomic(final) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(final: str | Path, data: bytes) -> None:
    with atomic(final) as tmp:
        tmp.write_bytes(data)


def is_disk_full(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)


def describe(exc: OSError) -> str:
    """One line for an OSError, with the path it concerns."""
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


def remove_stale(folder: Path, wait_s: float = 0.0) -> list[Path]:
    """Remove the hidden temporaries (``.NAME.aerotrack-tmp-PID``) of dead processes in ``folder``; with
    ``wait_s``, wait that long for the owners of the others to end (killed workers) first."""
    import time

    gone: list[Path] = []
    deadline = time.monotonic() + wait_s
    while True:
        try:
            entries = list(Path(folder).glob(f".*{TMP_TAG}*"))
        except OSError:
            return gone
        alive = 0
        for stale in entries:
            pid = stale.name.rsplit("-", 1)[-1]
            if not pid.isdigit():
                continue
            if _alive(int(pid)) and int(pid) != os.getpid():
                alive += 1
            elif int(pid) != os.getpid():
                remove(stale)
                gone.append(stale)
        if not alive or time.monotonic() >= deadline:
            return gone
        time.sleep(0.1)
