"""The results table: rows streamed to Parquet part files, compacted into ``trials.parquet`` at the end.

Why parts: a ``ParquetWriter`` killed before ``close()`` leaves a file without its footer, which no
reader opens. So rows are buffered in memory only up to a batch (a few hundred rows, or a few
seconds) and each batch becomes its own small file, ``parts/part-NNNNNN.parquet``, written through a
temporary file and a rename (:func:`prosthand._files.write_atomic`): a part is there whole or not
at all, whatever kills the sweep. The rows of a sweep are the union of ``trials.parquet`` (when an
earlier session finished) and the parts, each trial id counted once (the first one found wins), and
:func:`compact` writes that union into ``trials.parquet``, one row group per few thousand rows,
through a temporary file (memory: one row group, whatever the number of trials).

Every file carries the sweep's identity and the package versions in its schema metadata
(key ``prosthand.sweep``, JSON).
"""

from __future__ import annotations

import io
import json
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .._files import remove_stale_temporaries, write_atomic, write_atomic_with
from ..errors import OutputError

__all__ = ["PARTS", "TABLE", "METADATA_KEY", "schema", "PartWriter", "part_files", "iter_batches", "done_mask",
           "compact", "read_columns", "read_metadata"]

PARTS = "parts"
TABLE = "trials.parquet"
METADATA_KEY = b"prosthand.sweep"
_PART = re.compile(r"part-(\d{6,})\.parquet")
_ROW_GROUP = 4096


def schema(factor_columns: list[tuple[str, str]], metric_columns: list[str], metadata: dict[str, Any]) -> pa.Schema:
    """The table's schema: ids, status, factors, per-joint metrics, summary columns; `metadata` as JSON."""
    fields = [pa.field("trial", pa.int64(), nullable=False), pa.field("seed", pa.int64(), nullable=False),
              pa.field("status", pa.string(), nullable=False), pa.field("reason", pa.string())]
    fields += [pa.field(name, pa.string() if kind == "string" else pa.float64()) for name, kind in factor_columns]
    fields += [pa.field(name, pa.float64()) for name in metric_columns]
    fields += [pa.field("worst_deg", pa.float64()), pa.field("worst_joint", pa.string()),
               pa.field("all_below_1deg", pa.bool_()), pa.field("steps", pa.int64()),
               pa.field("wall_time_s", pa.float64()), pa.field("worker", pa.string())]
    return pa.schema(fields, metadata={METADATA_KEY: json.dumps(metadata, sort_keys=True).encode()})


def part_files(folder: Path) -> list[Path]:
    """The part files of `folder`, in the order they were written."""
    parts = folder / PARTS
    if not parts.is_dir():
        return []
    found = [(int(m.group(1)), parts / e) for e in os.listdir(parts) if (m := _PART.fullmatch(e))]
    return [p for _, p in sorted(found)]


class PartWriter:
    """Buffers rows and writes them as part files (each atomically) every `batch_rows` rows or `batch_s` seconds.

    Args:
        folder: The sweep folder. schema: The table's. batch_rows, batch_s: When to write a part.
    """

    def __init__(self, folder: Path, table_schema: pa.Schema, *, batch_rows: int = 256, batch_s: float = 5.0) -> None:
        self.folder = folder
        self.schema = table_schema
        self.batch_rows, self.batch_s = batch_rows, batch_s
        self._rows: list[dict[str, Any]] = []
        self._since = time.monotonic()
        (folder / PARTS).mkdir(exist_ok=True)
        remove_stale_temporaries(folder / PARTS)
        existing = part_files(folder)
        self._next = int(_PART.fullmatch(existing[-1].name).group(1)) + 1 if existing else 0
        self.written = 0

    def add(self, rows: list[dict[str, Any]]) -> None:
        self._rows.extend(rows)
        if len(self._rows) >= self.batch_rows or time.monotonic() - self._since >= self.batch_s:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as the next part file (nothing when there are none)."""
        self._since = time.monotonic()
        if not self._rows:
            return
        table = pa.Table.from_pylist(self._rows, schema=self.schema)
        buffer = io.BytesIO()
        pq.write_table(table, buffer)
        write_atomic(self.folder / PARTS / f"part-{self._next:06d}.parquet", buffer.getvalue())
        self._next += 1
        self.written += len(self._rows)
        self._rows = []


def _sources(folder: Path) -> list[Path]:
    table = folder / TABLE
    return ([table] if table.is_file() else []) + part_files(folder)


def iter_batches(folder: Path, columns: list[str] | None = None) -> Iterator[pa.RecordBatch]:
    """The sweep's rows, batch by batch, each trial id once (``trials.parquet`` first, then the parts)."""
    seen = np.zeros(0, dtype=bool)  # by trial id: one byte per trial, whatever the rows hold
    for path in _sources(folder):
        try:
            handle = pq.ParquetFile(path)
        except (pa.ArrowException, OSError) as exc:
            raise OutputError(f"{path}: cannot be read as Parquet ({exc}); it is not a part of this sweep: move it "
                              "away and run --resume again (its trials will be run again)") from None
        wanted = None if columns is None else list(dict.fromkeys(["trial", *columns]))
        for batch in handle.iter_batches(batch_size=_ROW_GROUP, columns=wanted):
            ids = batch.column("trial").to_numpy()
            if ids.size and ids.max() >= seen.size:
                seen = np.concatenate([seen, np.zeros(max(int(ids.max()) + 1 - seen.size, seen.size), dtype=bool)])
            keep = ~seen[ids]
            first = np.zeros(ids.size, dtype=bool)
            first[np.unique(ids, return_index=True)[1]] = True
            keep &= first  # a trial id twice within one batch: the first row
            seen[ids] = True
            if not keep.all():
                batch = batch.filter(pa.array(keep))
            if columns is not None and "trial" not in columns:
                batch = batch.drop_columns(["trial"])
            if batch.num_rows:
                yield batch


def done_mask(folder: Path, trials: int) -> np.ndarray:
    """(trials,) booleans: which trial ids have a row already."""
    mask = np.zeros(trials, dtype=bool)
    for batch in iter_batches(folder, ["trial"]):
        ids = batch.column("trial").to_numpy()
        mask[ids[(ids >= 0) & (ids < trials)]] = True
    return mask


def read_columns(folder: Path, columns: list[str]) -> dict[str, np.ndarray]:
    """Whole columns of the sweep (for the summary and plots: a few numbers per trial)."""
    parts: dict[str, list[Any]] = {c: [] for c in columns}
    for batch in iter_batches(folder, columns):
        for c in columns:
            parts[c].append(batch.column(c).to_numpy(zero_copy_only=False))
    return {c: np.concatenate(v) if v else np.zeros(0) for c, v in parts.items()}


def read_metadata(path: Path) -> dict[str, Any]:
    """The ``prosthand.sweep`` metadata of a Parquet file of a sweep."""
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta.get(METADATA_KEY, b"{}"))


def compact(folder: Path, table_schema: pa.Schema) -> Path:
    """Write the union of the rows into ``trials.parquet`` (atomically), then remove the part files.

    Returns:
        The table's path.
    """
    parts = part_files(folder)

    def write(stream) -> None:
        with pq.ParquetWriter(stream, table_schema) as writer:
            pending: list[pa.RecordBatch] = []
            count = 0
            for batch in iter_batches(folder):
                pending.append(pa.RecordBatch.from_arrays(batch.columns, schema=table_schema))
                count += batch.num_rows
                if count >= _ROW_GROUP:
                    writer.write_table(pa.Table.from_batches(pending, table_schema))
                    pending, count = [], 0
            if pending:
                writer.write_table(pa.Table.from_batches(pending, table_schema))

    target = write_atomic_with(folder / TABLE, write)
    for part in parts:  # their rows are in the table now (a part left by a kill here is skipped as a duplicate)
        part.unlink(missing_ok=True)
    try:
        (folder / PARTS).rmdir()
    except OSError:
        pass
    return target
