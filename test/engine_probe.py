"""A study task function for test_study_engine: pneumatic_eval.study.trial.run_trial, with a
log of which worker process started and finished each trial, and one trial (the victim) that
on its first attempt waits to be killed with its worker. Importable by the Dask workers the
test starts (test/ is on their PYTHONPATH)."""
import os
import time
from pathlib import Path

from pneumatic_eval.study.trial import run_trial

VICTIM_WAIT_S = 120.0        # s the victim's first attempt waits to be killed (a hang guard)


class LoggedTrial:
    """``run_trial`` that writes ``<index>.<pid>.started`` and ``.finished`` into
    ``log_dir``; trial ``victim``'s first attempt writes ``victim.pid`` (its process id) and
    sleeps instead of running."""

    def __init__(self, log_dir: str, victim: int):
        self.log_dir = log_dir
        self.victim = victim

    def __call__(self, task):
        log = Path(self.log_dir)
        pid = os.getpid()
        (log / f'{task.index}.{pid}.started').touch()
        if task.index == self.victim:
            try:
                os.close(os.open(log / 'victim.claimed', os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass                                  # a re-run: run it
            else:
                (log / 'victim.pid.tmp').write_text(str(pid))
                os.replace(log / 'victim.pid.tmp', log / 'victim.pid')
                time.sleep(VICTIM_WAIT_S)
        row = run_trial(task)
        (log / f'{task.index}.{pid}.finished').touch()
        return row
