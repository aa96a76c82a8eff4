"""A study's output directory: its rows as a Parquet dataset, resumable (ROS-free).

Layout of ``--out DIR``::

    DIR/study.json            the marker: the study's hash, the spec, the settings
    DIR/.lock                 held (flock) by the one study process writing into DIR
    DIR/rows/part-*.parquet   the rows, a few hundred per file, each row in exactly one file
    DIR/summary.json, DIR/figures/   (:mod:`.summary`, :mod:`.figures`)

Parquet (through pyarrow) because the rows are a table of typed columns (one per metric and
per drawn parameter) that every analysis tool reads directly (pyarrow, pandas, polars,
DuckDB, R's arrow, Spark); it is compressed and columnar, so a summary reads only the
columns it needs; and a *dataset* is a directory of part files, so rows are added by adding
a file: each part is written to a temporary name in the same directory and renamed into
place (atomic on POSIX), so a killed study leaves whole parts only, never a torn file, and a
row is in the dataset once or not at all. CSV would lose the types and rewrite or append to
one file; one SQLite or HDF5 file would need its own transaction handling on a kill.

Only the client process writes (the rows come back to it from the engine): a resumed study
reads the keys (law, mode, trial) already present and runs only the missing trials; a key
seen twice is dropped by the writer (:meth:`RowWriter.add`).

The **hash**: :func:`study_hash` covers what the draws and the trials depend on (the
effective trial settings after config/ and --params-file, the distributions, the seed, the
failure bounds); each row carries :func:`law_hash` of it and its law's parameter values. A
DIR made by another spec is refused (:func:`claim`), and so are rows of a law whose
parameters changed (:func:`check_rows`). ``trials_per_law``, ``laws`` and ``law_model`` are
not in the hash: raising the count, adding a law or the other law model resumes the study.
"""
from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .trial import DRAW_PREFIX, ROW_COLUMNS

MARKER = 'study.json'
ROWS = 'rows'
LOCK = '.lock'
#: The row format; a directory of another format is refused.
FORMAT = 1


class OutputError(Exception):
    """The output directory cannot be used; the message says why and what to do."""


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(',', ':'), default=list)


def study_hash(spec, settings) -> str:
    """The hash of what every trial depends on (module docstring), 16 hex digits."""
    body = {'format': FORMAT, 'settings': dataclasses.asdict(settings), 'seed': spec.seed,
            'distributions': spec.canonical()['distributions']}
    return hashlib.sha256(_canonical(body).encode()).hexdigest()[:16]


def law_hash(common: str, law: str, law_values: tuple) -> str:
    """A row's ``spec_hash``: the study's hash, the law and its parameter values."""
    body = {'study': common, 'law': law, 'values': [list(p) for p in law_values]}
    return hashlib.sha256(_canonical(body).encode()).hexdigest()[:16]


def arrow_schema(distributions) -> pa.Schema:
    """The rows' schema: :data:`~.trial.ROW_COLUMNS`, then ``draw.<name>`` per
    distribution (int64 for an integer parameter, else float64)."""
    fields = [pa.field(name, pa.type_for_alias(kind)) for name, kind in ROW_COLUMNS]
    fields += [pa.field(DRAW_PREFIX + d.name, pa.int64() if d.integer else pa.float64())
               for d in distributions]
    return pa.schema(fields)


def claim(directory: Path, marker: dict) -> None:
    """Make ``directory`` this study's, or refuse it.

    New or empty: created, ``study.json`` written from ``marker`` (which holds
    ``study_hash``). Holding ``study.json``: accepted if its hash and format are the same.

    :raises OutputError: not a directory, someone else's files, or another study's.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise OutputError(f'--out {directory}: exists and is not a directory')
    try:
        directory.mkdir(parents=True, exist_ok=True)
        entries = sorted(p.name for p in directory.iterdir())
    except OSError as exc:
        raise OutputError(f'--out {directory}: {exc.strerror or exc}') from None
    path = directory / MARKER
    if MARKER in entries:
        try:
            earlier = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise OutputError(f'--out {directory}: its {MARKER} is unreadable ({exc}); '
                              'choose a new directory') from None
        if earlier.get('format') != FORMAT or earlier.get('study_hash') != marker[
                'study_hash']:
            raise OutputError(
                f'--out {directory}: holds a study of another spec (hash '
                f'{earlier.get("study_hash")}, this spec {marker["study_hash"]}: the '
                'distributions, seed, trial, failure bounds or nominal model differ); '
                'choose a new --out directory, or delete that one')
        return
    if entries:
        shown = ', '.join(entries[:3]) + (', ...' if len(entries) > 3 else '')
        raise OutputError(f'--out {directory}: not empty ({len(entries)} entries: {shown}) '
                          'and not a study; choose a new or empty directory')
    _write_atomic(path, json.dumps(dict(marker, format=FORMAT, created_utc=time.strftime(
        '%Y-%m-%dT%H:%M:%SZ', time.gmtime())), indent=2, default=list) + '\n')


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    tmp.write_text(text)
    os.replace(tmp, path)


class Lock:
    """``DIR/.lock`` held with flock while a study writes into DIR (a second study into
    the same DIR at the same time would run the same trials twice)."""

    def __init__(self, directory: Path):
        self.path = Path(directory) / LOCK
        self._file = None

    def __enter__(self):
        self._file = open(self.path, 'a')
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.close()
            raise OutputError(f'--out {self.path.parent}: another study is writing into it '
                              '(its lock is held); wait for it to end') from None
        return self

    def __exit__(self, *exc):
        self._file.close()
        return False


def part_files(directory: Path) -> list[Path]:
    """The dataset's part files, in name (= write) order."""
    rows = Path(directory) / ROWS
    return sorted(rows.glob('part-*.parquet')) if rows.is_dir() else []


def remove_partial_parts(directory: Path) -> int:
    """Remove the temporary part files a killed study left (never renamed into the dataset,
    so never rows of it); call with the lock held. Returns how many."""
    rows = Path(directory) / ROWS
    partial = list(rows.glob('.part-*.tmp')) if rows.is_dir() else []
    for path in partial:
        path.unlink()
    return len(partial)


def read_rows(directory: Path, columns: list | None = None) -> pa.Table | None:
    """Every row of ``directory`` (``columns`` only, if given), or None when there are
    none. Parts of one study share one schema (the hash covers the distributions)."""
    tables = [pq.read_table(p, columns=columns) for p in part_files(directory)]
    tables = [t for t in tables if t.num_rows]
    return pa.concat_tables(tables, promote_options='permissive') if tables else None


def check_rows(directory: Path, expected: dict) -> set:
    """The keys (law, mode, trial) already in ``directory`` of the laws in ``expected``
    ({law: its spec_hash}).

    :raises OutputError: a row of one of those laws carries another hash (the law's
        parameters changed since), or a key is there twice (a part written by something
        else).
    """
    table = read_rows(directory, ['law', 'mode', 'trial', 'spec_hash'])
    done = set()
    if table is None:
        return done
    changed = {}
    for law, mode, index, digest in zip(*(table.column(c).to_pylist() for c in (
            'law', 'mode', 'trial', 'spec_hash'))):
        if law not in expected:
            continue
        if digest != expected[law]:
            changed[law] = changed.get(law, 0) + 1
            continue
        if (law, mode, index) in done:
            raise OutputError(f'--out {directory}: the row ({law}, {mode}, trial {index}) '
                              'is there twice: its rows were not written by one study; '
                              'choose a new --out directory')
        done.add((law, mode, index))
    if changed:
        raise OutputError(
            f'--out {directory}: holds rows of ' + ', '.join(
                f'{law} ({n} rows)' for law, n in sorted(changed.items()))
            + ' run with other law parameters (config/nodes.yaml or --params-file changed); '
            'choose a new --out directory, or delete that one')
    return done


class RowWriter:
    """Collects rows in the client process and writes them as part files: every
    ``flush_rows`` rows or ``flush_seconds`` s, and on :meth:`close`.

    :param done: keys already in the dataset; a row of such a key (or one already added)
        is dropped, so each key is written once.
    """

    def __init__(self, directory: Path, schema: pa.Schema, done: set = frozenset(),
                 flush_rows: int = 250, flush_seconds: float = 5.0):
        self.directory = Path(directory) / ROWS
        self.schema = schema
        self.seen = set(done)
        self.flush_rows, self.flush_seconds = flush_rows, flush_seconds
        self.written = 0
        self.dropped = 0
        self._buffer: list[dict] = []
        self._last = time.monotonic()
        self._parts = 0

    def add(self, row: dict) -> bool:
        """Buffer ``row``; False (dropped) if its key was seen before."""
        key = (row['law'], row['mode'], row['trial'])
        if key in self.seen:
            self.dropped += 1
            return False
        self.seen.add(key)
        self._buffer.append(row)
        if (len(self._buffer) >= self.flush_rows
                or time.monotonic() - self._last >= self.flush_seconds):
            self.flush()
        return True

    def flush(self) -> None:
        """Write the buffered rows as one part file (temporary name, then renamed)."""
        self._last = time.monotonic()
        if not self._buffer:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(self._buffer, schema=self.schema)
        name = (f'part-{time.strftime("%Y%m%dT%H%M%S", time.gmtime())}-{os.getpid()}-'
                f'{self._parts:05d}.parquet')
        tmp = self.directory / f'.{name}.tmp'
        pq.write_table(table, tmp, compression='zstd')
        with open(tmp, 'rb') as f:
            os.fsync(f.fileno())
        os.replace(tmp, self.directory / name)
        self._parts += 1
        self.written += len(self._buffer)
        self._buffer = []

    def close(self) -> None:
        self.flush()
