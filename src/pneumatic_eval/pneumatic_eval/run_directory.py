"""compare's output directory: which directory it may write into, and how a run it replaces
is kept until the new one is complete (ROS-free).

* A directory that does not exist, or is empty, becomes compare's: :data:`MARKER` is written
  into it. A non-empty directory without the marker holds someone else's files: it is
  refused (:class:`OutputError`) unless ``force``.
* In compare's own directory (or a forced one), nothing is removed before it is replaced:
  a controller's earlier run ``DIR/<c>`` is moved to ``DIR/<c>.previous`` before its new
  trial starts and removed only when every trial of the invocation has completed
  (:meth:`Replacements.commit`). If the invocation does not complete (a node failed,
  Ctrl-C), every earlier run is moved back and every attempt of the invocation goes to
  ``DIR/<c>.incomplete`` (:meth:`Replacements.abort`), also where there was no earlier
  run, so the directory holds the earlier runs and the earlier summary.json again, and
  ``DIR/<c>`` is only ever a complete run.
* A ``DIR/<c>.previous`` left by a compare that was killed is the last complete run: it
  is kept, and the killed attempt in ``DIR/<c>`` is what goes to ``DIR/<c>.incomplete``
  (when the run is replaced, :meth:`Replacements.begin`, or kept, :func:`recover`).
"""
import json
import os
import shutil
import time
from pathlib import Path

#: The file that marks a directory as made by compare.
MARKER = '.pneumatic_compare'
PREVIOUS = '.previous'
INCOMPLETE = '.incomplete'


class OutputError(Exception):
    """The output directory cannot be used; the message says why and what to do."""


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def claim(directory: Path, force: bool = False) -> bool:
    """Make ``directory`` compare's output directory, or refuse it.

    :param force: write into a non-empty directory that compare did not make (files of
        the same names are then replaced; the directory does not become compare's).
    :returns: True if the directory is compare's own (marked), False if forced.
    :raises OutputError: not a directory, not writable, or someone else's files (without
        ``force``).
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise OutputError(f'--out {directory}: exists and is not a directory')
    try:
        directory.mkdir(parents=True, exist_ok=True)
        entries = sorted(p.name for p in directory.iterdir())
        if MARKER in entries:
            return True
        if entries and not force:
            shown = ', '.join(entries[:3]) + (', ...' if len(entries) > 3 else '')
            raise OutputError(
                f'--out {directory}: not empty ({len(entries)} entries: {shown}) and not made '
                'by compare; choose a new or empty directory, or add --force to replace '
                'files of the names compare writes')
        if entries:
            return False
        (directory / MARKER).write_text(json.dumps(
            {'created_by': 'pneumatic_eval compare', 'pid': os.getpid(),
             'created_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}) + '\n')
        return True
    except OSError as exc:
        raise OutputError(f'--out {directory}: {exc.strerror or exc}') from None


class Replacements:
    """The runs ``DIR/<name>`` one invocation replaces (see the module docstring).

    :param directory: the output directory (claimed).
    """

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self._started = []

    def begin(self, name: str) -> Path:
        """Make way for a new run ``DIR/<name>``: the earlier run moves to
        ``<name>.previous``. Returns the (now absent) run directory."""
        run, previous = self.directory / name, self.directory / (name + PREVIOUS)
        if previous.exists():
            if run.exists() or run.is_symlink():
                self._move(run, self.directory / (name + INCOMPLETE))
        elif run.exists() or run.is_symlink():
            run.rename(previous)
        self._started.append(name)
        return run

    def commit(self) -> None:
        """Every trial completed: remove the earlier runs that were replaced."""
        while self._started:
            _remove(self.directory / (self._started[-1] + PREVIOUS))
            self._started.pop()

    def abort(self) -> list[str]:
        """The invocation did not complete: put every earlier run back, and move each
        attempt to ``DIR/<name>.incomplete``. Nothing to do after :meth:`commit`; a run is
        forgotten only once it is handled, so a second call finishes an interrupted one.

        :returns: one line per run, naming where the earlier run and this attempt are.
        """
        notes = []
        while self._started:
            name = self._started[-1]
            run, previous = self.directory / name, self.directory / (name + PREVIOUS)
            incomplete = self.directory / (name + INCOMPLETE)
            attempt = run.exists() or run.is_symlink()
            if attempt:
                self._move(run, incomplete)
            there = f'this attempt is in {incomplete}'
            if previous.exists():
                previous.rename(run)
                notes.append(f'the earlier {name} run is kept in {run}'
                             + (f'; {there}' if attempt else ''))
            elif attempt:
                notes.append(f'no earlier {name} run; {there}')
            self._started.pop()
        return notes

    @staticmethod
    def _move(source: Path, target: Path) -> None:
        """Move ``source`` to ``target``, replacing an earlier attempt there."""
        _remove(target)
        source.rename(target)


def recover(directory: Path, name: str) -> bool:
    """Undo what a killed compare left of the run ``DIR/<name>`` it was replacing, for a
    run this invocation keeps: the last complete run comes back from ``<name>.previous``,
    the killed attempt goes to ``<name>.incomplete``.

    :returns: True if ``DIR/<name>`` is a complete run afterwards (it exists).
    """
    directory = Path(directory)
    run, previous = directory / name, directory / (name + PREVIOUS)
    if previous.exists():
        if run.exists() or run.is_symlink():
            Replacements._move(run, directory / (name + INCOMPLETE))
        previous.rename(run)
    return run.is_dir()
