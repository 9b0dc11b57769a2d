"""Campaign results on disk: the append-only, ``kill -9``-safe record file, atomic writes, and one
writer (and one spec) per campaign folder (docs/experiments.md "Crash safety and resume")."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from synsimplex.errors import Error
from synsimplex.safe_load import check_output_path, load_json, one_line


class CampaignError(Error, RuntimeError):
    """A campaign cannot start or cannot go on; the message names the field, value or task."""

    #: the CLI's exit status for this error (None: the command decides); 1 is a safety violation's
    exit_status: int | None = None


class CorruptRecordsError(CampaignError):
    """The campaign folder's ``records.jsonl`` is corrupt (bad input: exit 2, never 1, which is
    reserved for a safety violation; issue 21)."""

    exit_status = 2


class RecordStore:
    """Append-only JSON Lines file of finished episodes, safe against ``kill -9``.

    Each record is written as one line, flushed and fsync'ed before the next; a line without
    its terminating newline at the end of the file is a torn write and is cut off on open (so is
    a last line that is not a JSON record, which only a torn write followed by an external append
    can produce). A bad line anywhere else is corruption and an error naming the line.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._fh = None
        self.dropped_torn_bytes = 0

    def read(self) -> list[dict]:
        """Records in the file (without a torn last line); [] when the file does not exist."""
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        records, good_end = self._parse(data)
        self.dropped_torn_bytes = len(data) - good_end
        return records

    def _parse(self, data: bytes) -> tuple[list[dict], int]:
        records: list[dict] = []
        pos = 0
        lines = data.split(b"\n")
        for i, line in enumerate(lines):
            last = i == len(lines) - 1
            if last:  # no newline after it: torn (or empty tail)
                break
            try:
                rec = load_json(line)  # the hardened reader: depth, duplicate keys, integers, UTF-8
                if not isinstance(rec, dict) or "key" not in rec:
                    raise ValueError("not a record")
            except ValueError as exc:
                if i == len(lines) - 2 and lines[-1] == b"":
                    break  # garbage in the very last line: treat as torn too
                raise CorruptRecordsError(f"results file {self.path} is corrupt at line {i + 1}: {line[:80]!r} "
                                          f"({one_line(str(exc), 120)})") from None
            records.append(rec)
            pos += len(line) + 1
        return records, pos

    def open_for_append(self) -> None:
        """Open for appending, first cutting off a torn last line."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            data = self.path.read_bytes()
            _, good_end = self._parse(data)
            if good_end < len(data):
                with open(self.path, "r+b") as fh:
                    fh.truncate(good_end)
                    fh.flush()
                    os.fsync(fh.fileno())
                self.dropped_torn_bytes = len(data) - good_end
        self._fh = open(self.path, "ab")

    def append(self, record: dict) -> None:
        line = json.dumps(finite_or_none(record), sort_keys=True, default=_json_default).encode() + b"\n"
        assert self._fh is not None, "open_for_append() first"
        self._fh.write(line)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class CampaignFolder:
    """One writer per campaign folder, and one spec per folder (issue 11), as a context manager.

    Entering creates the folder, takes an exclusive non-blocking ``flock`` on ``DIR/.writer.lock``
    (held until exit; the kernel drops it when the process dies, ``kill -9`` included, so a stale
    lock never blocks a restart) and compares the spec's digest with ``DIR/spec.digest`` (written
    on first use): a second writer, a different spec, or a folder that cannot be written is a
    :class:`CampaignError` naming the folder, before anything is written.
    """

    LOCK_NAME = ".writer.lock"
    DIGEST_NAME = "spec.digest"

    def __init__(self, folder: Path | str, spec_digest: str | None = None) -> None:
        self.folder = Path(folder)
        self.spec_digest = spec_digest
        self._fh = None

    def __enter__(self) -> "CampaignFolder":
        import fcntl

        lock = self.folder / self.LOCK_NAME
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._fh = open(lock, "a+")
        except OSError as exc:
            raise CampaignError(f"--out {str(self.folder)!r}: cannot write there: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.seek(0)
            holder = self._fh.read().strip() or "?"
            self._fh.close()
            self._fh = None
            raise CampaignError(f"--out {str(self.folder)!r} is being written by another campaign (pid {holder}; "
                                f"lock {lock}); wait for it or choose another --out") from None
        try:
            self._fh.seek(0)
            self._fh.truncate()
            self._fh.write(f"{os.getpid()}\n")
            self._fh.flush()
            self._check_digest()
        except BaseException:
            self.__exit__()
            raise
        return self

    def _check_digest(self) -> None:
        if self.spec_digest is None:
            return
        path = self.folder / self.DIGEST_NAME
        try:
            stored = path.read_text(encoding="utf-8").strip() if path.exists() else None
            if stored is None:
                atomic_write_text(path, self.spec_digest + "\n")
        except OSError as exc:
            raise CampaignError(f"--out {str(self.folder)!r}: cannot write there: {exc.strerror or exc}") from None
        if stored is not None and stored != self.spec_digest:
            raise CampaignError(f"--out {str(self.folder)!r} holds another campaign (spec digest {stored[:12]}, this "
                                f"spec {self.spec_digest[:12]}): its records would mix; choose another --out")

    def __exit__(self, *exc: Any) -> None:
        if self._fh is not None:
            self._fh.close()  # closing the file releases the flock
            self._fh = None


def _json_default(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    if isinstance(obj, (set, tuple)):
        return list(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _umask_mode() -> int:
    """The mode a normally created file gets (mkstemp's temp files are 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def publish(tmp: str | Path, path: Path) -> None:
    """Give a finished temp file normal permissions and move it over ``path`` atomically."""
    os.chmod(tmp, _umask_mode())
    os.replace(tmp, path)


@contextmanager
def atomic_output(path: Path, suffix: str = ".tmp") -> Iterator[str]:
    """A temp file's path in ``path``'s folder (created, with its parents) to write the output to;
    when the block ends it is published over ``path`` atomically (:func:`publish`), and removed
    if the block raises. Readers of ``path`` see the old file or the whole new one, never a part."""
    path = check_output_path(path)  # never replace a device node, FIFO or folder (issue 21)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        publish(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file in the same folder + fsync + os.replace."""
    with atomic_output(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite float (inf distance when no obstacle is ahead, NaN) replaced
    by ``None``, so that the JSON written is standard JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    try:
        import numpy as np

        if isinstance(obj, np.floating):
            return finite_or_none(float(obj))
        if isinstance(obj, np.ndarray):
            return finite_or_none(obj.tolist())
    except ImportError:  # pragma: no cover
        pass
    return obj

