"""Where a config comes from and how it is read: a file, a config shipped with the
package, or standard input.

A config is named (``--config``, or the ``path`` of :func:`fem.config.load`) by

1. a path that exists: that file.  It must be a regular file (or a symlink to one) of at
   most :data:`MAX_BYTES`; a directory, a FIFO, a device (``/dev/zero``), a socket, a
   symlink loop or a broken symlink is refused by name before anything is opened, since
   reading ``/dev/zero`` never ends and opening a FIFO waits for a writer;
2. otherwise a shipped config, by its name with or without ``.toml``: ``paper`` (the
   paper's towing tank), ``examples/tip_mass``, ... (:func:`shipped`), so that the default
   run works from any folder once the package is installed;
3. otherwise nothing: :class:`FileNotFoundError`, listing the shipped names.

The text is UTF-8, with or without a byte-order mark (Windows editors write one; TOML
itself does not allow it).

The shipped configs are ``fem/data/``; in the repository its entries are links to
``data/paper.toml`` and ``data/examples/``, the one copy of each file that the tests and
the documentation name.
"""

from __future__ import annotations

import codecs
import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO

__all__ = ["MAX_BYTES", "SHIPPED", "ConfigFileError", "read", "read_stream", "resolve", "shipped"]

SHIPPED = Path(__file__).resolve().parent / "data"

# The largest config: the paper's is 4 kB, a custom system with hundreds of spans some
# 100 kB; 10 MB is a wrong file (a results file, a log), and it bounds what is read from a
# file that grows or a pseudo-file whose size says 0.
MAX_BYTES = 10 * 2**20

_KINDS = {
    stat.S_IFDIR: "a directory",
    stat.S_IFIFO: "a named pipe (FIFO)",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
}


class ConfigFileError(ValueError):
    """A config file that exists but cannot be used as one (not a regular file, too
    large, unreadable, not UTF-8): a user error naming the file."""


def shipped() -> dict[str, Path]:
    """The configs shipped with the package: name (``paper``, ``examples/tip_mass``) ->
    file; the top folder's first, each folder's sorted by name."""
    found: dict[str, Path] = {}
    if SHIPPED.is_dir():
        found.update((p.stem, p) for p in sorted(SHIPPED.glob("*.toml")))
        for sub in sorted(p for p in SHIPPED.iterdir() if p.is_dir()):
            found.update((f"{sub.name}/{p.stem}", p) for p in sorted(sub.glob("*.toml")))
    return found


def _names() -> str:
    names = list(shipped())
    return ", ".join(names) if names else "none (the package's fem/data is missing)"


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def _refuse_kind(spec: object, mode: int) -> None:
    if stat.S_ISREG(mode):
        return
    kind = _KINDS.get(stat.S_IFMT(mode), "of an unknown kind")
    hint = "give a TOML file"
    stdin = str(spec) in ("/dev/stdin", "/dev/fd/0", "/proc/self/fd/0")
    if stdin:
        kind = f"standard input, here {kind}"
    if stdin or stat.S_ISFIFO(mode):  # what `-` is for
        hint += " (`--config -` reads standard input, in studies.run and cableloop run)"
    raise ConfigFileError(f"config file {spec} is {kind}, not a regular file: {hint}")


def resolve(spec: str | os.PathLike[str]) -> Path:
    """The file that ``spec`` names (see the module's docstring), checked but not read.

    Raises :class:`FileNotFoundError` (neither a file nor a shipped name; a broken
    symlink) or :class:`ConfigFileError` (a directory, FIFO, device, socket, symlink
    loop, a file larger than :data:`MAX_BYTES`, or one that cannot be examined).
    """
    text = os.fspath(spec)
    if text == "-":
        raise ConfigFileError(
            "config '-' (standard input) is read by studies.run (cableloop run) only: "
            "give a file or a shipped name here"
        )
    if not text.strip():
        raise FileNotFoundError(f"config file not found: {text!r} (shipped: {_names()})")
    path = Path(text)
    try:
        os.lstat(path)  # the name itself: a symlink that leads nowhere still "exists"
    except FileNotFoundError:
        return _shipped(text)
    except NotADirectoryError:  # a component of the path is a file
        return _shipped(text)
    except ValueError:  # a NUL byte
        raise ConfigFileError(f"config file name {text!r} holds a NUL byte") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:  # a loop in a component
            raise ConfigFileError(
                f"config file {text} is a symlink loop (a folder on its path): give a TOML file"
            ) from None
        raise ConfigFileError(f"config file {text} cannot be examined: {exc.strerror}") from None
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(
            f"config file {text} is a broken symlink (to {os.readlink(path)}): give a TOML file"
        ) from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ConfigFileError(
                f"config file {text} is a symlink loop (it leads back to itself): give a TOML file"
            ) from None
        raise ConfigFileError(f"config file {text} cannot be examined: {exc.strerror}") from None
    _refuse_kind(text, st.st_mode)
    if st.st_size > MAX_BYTES:
        raise ConfigFileError(
            f"config file {text} is {_mb(st.st_size)}: a config is at most {_mb(MAX_BYTES)} "
            "(is it the right file?)"
        )
    return path


def _shipped(text: str) -> Path:
    name = text.strip().replace("\\", "/")
    name = name.removesuffix(".toml")
    known = shipped()
    if name in known:
        return known[name]
    raise FileNotFoundError(
        f"config file not found: {text}, and no shipped config has that name (shipped: {_names()})"
    )


def _decode(data: bytes, label: str) -> str:
    skip = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        utf16 = data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE))
        why = "; it is UTF-16: save it as UTF-8" if utf16 else ""
        raise ConfigFileError(
            f"{label}: not valid TOML: not UTF-8 text (byte {exc.start + skip}: {exc.reason}{why})"
        ) from None


def _read_bounded(stream: BinaryIO, label: str) -> bytes:
    data = stream.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise ConfigFileError(
            f"{label} holds more than {_mb(MAX_BYTES)}: a config is at most that (is it the "
            "right file?)"
        )
    return data


def read(spec: str | os.PathLike[str]) -> tuple[Path, str]:
    """The file that ``spec`` names (:func:`resolve`) and its text.

    Raises what :func:`resolve` raises, and :class:`ConfigFileError` if the file cannot
    be read or is not UTF-8.
    """
    path = resolve(spec)
    try:
        # O_NONBLOCK: should the name have become a FIFO since it was checked, opening it
        # returns at once instead of waiting for a writer (the check below refuses it)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise ConfigFileError(f"config file {path} cannot be read: {exc.strerror}") from None
    with os.fdopen(fd, "rb") as fh:
        _refuse_kind(path, os.fstat(fd).st_mode)
        try:
            data = _read_bounded(fh, f"config file {path}")
        except OSError as exc:
            raise ConfigFileError(f"config file {path} cannot be read: {exc.strerror}") from None
    return path, _decode(data, str(path))


def read_stream(stream: BinaryIO, label: str = "standard input") -> str:
    """The text of a config read from ``stream`` (``sys.stdin.buffer`` for
    ``--config -``), at most :data:`MAX_BYTES`; :class:`ConfigFileError` otherwise."""
    try:
        data = _read_bounded(stream, label)
    except OSError as exc:
        raise ConfigFileError(f"{label} cannot be read: {exc.strerror}") from None
    return _decode(data, label)
