"""The errors the results files raise, importable without h5py or NumPy (the command
lines catch them; ``--help`` must stay fast)."""

from __future__ import annotations

__all__ = ["DamagedResultsError", "OutputPathError", "OutputError"]


class OutputPathError(ValueError):
    """The output file cannot be used (a directory, not HDF5, a read-only folder): a
    user error, raised before anything is written."""


class OutputError(OSError):
    """Writing a run failed part-way (a full disk, say): a fault.  The run is kept up to
    its last complete block, marked ``failed: ...``, where the file could still be
    written."""

    def __str__(self) -> str:
        return str(self.strerror)


class DamagedResultsError(ValueError):
    """A results file, or a run in it, is not as a writer leaves it: an attribute missing
    or of the wrong kind (``records = 'lots'``), a record count beyond the data, a file
    HDF5 cannot read.  The message names the file, the run and what is wrong; such a run
    is never read as complete.  A user error for the commands (exit code 2): replace the
    run (``--overwrite``) or read what is left with h5py."""

    def __init__(self, path: object, run: str | None, problem: str) -> None:
        self.path, self.run, self.problem = path, run, problem
        where = f"{path}" if run is None else f"{path}, run {run!r}"
        super().__init__(f"{where} is damaged: {problem}")
