"""The errors the results files raise, importable without h5py or NumPy (the command
lines catch them; ``--help`` must stay fast)."""

from __future__ import annotations

__all__ = ["OutputPathError", "OutputError"]


class OutputPathError(ValueError):
    """The output file cannot be used (a directory, not HDF5, a read-only folder): a
    user error, raised before anything is written."""


class OutputError(OSError):
    """Writing a run failed part-way (a full disk, say): a fault.  The run is kept up to
    its last complete block, marked ``failed: ...``, where the file could still be
    written."""

    def __str__(self) -> str:
        return str(self.strerror)
