"""A lock of the project's own on a results file, independent of HDF5's file locking.

HDF5's locking can be switched off (``HDF5_USE_FILE_LOCKING=FALSE``, which network
filesystems sometimes need), and then two processes can write one file and corrupt it.
Every writer here first takes an exclusive lock on a sidecar file ``<file>.lock`` in the
same folder, before the HDF5 file is opened; a second writer stops with
:class:`FileLockedError`, having touched nothing.

How: ``flock(LOCK_EX | LOCK_NB)`` on the sidecar.  The kernel drops the lock when the
holder's process dies, however it dies, so a killed run never leaves a stale lock.  The
holder deletes the sidecar while it still holds the lock, and a process that gets the lock
on a sidecar that has meanwhile been deleted or replaced (its inode is no longer the path's)
drops it and tries again: so no sidecar is left behind and no two holders can coexist.
Where the filesystem has no ``flock`` (ENOLCK, ENOSYS, EOPNOTSUPP), the sidecar is created
with ``O_EXCL`` instead and holds the holder's host and process id; a lock whose holder is a
dead process of this host is taken over, any other is refused with the sidecar's name.

The sidecar also keeps a *reserve* of disk space (:meth:`FileLock.reserve`): a writer that
hits a full disk frees it (:meth:`FileLock.free_reserve`) so that the status of its run and
the file's metadata can still be written.

Within one process the lock is re-entrant: a study that holds the lock of its output file
for all its runs lets each run's writer take it again.

A hard link is another name of the same file, with its own ``<name>.lock``: two writers, on
``x.h5`` and on a hard link ``y.h5``, both got their sidecar and destroyed the file ("wrong
B-tree signature", every earlier run lost).  So the holder also locks the file's identity,
its device and inode: ``flock`` on a second sidecar named after them, in a lock folder of
this user on this host (:func:`identity_dir`: ``$CABLELOOP_LOCK_DIR``, else
``$XDG_RUNTIME_DIR/cableloop-locks``, else ``/tmp/cableloop-locks-<uid>``), taken before
the HDF5 file is opened and again once the writer has created it (a new file has no inode
before; until then the path's lock covers it).  It holds the holder's line and the name it
writes through.  The same protocol as the path's sidecar (deleted by its holder while held,
retaken if replaced) leaves nothing behind; a sidecar a killed holder left is free (the
kernel dropped its ``flock``) and is taken over, so no stale lock can block a writer.
Rejected: a lock on the HDF5 file itself.  ``flock`` on it conflicts with HDF5's own
``flock`` in the same process (measured: h5py then fails to open the file, "unable to lock
file, errno = 11"), and a POSIX ``fcntl`` lock is dropped whenever the process closes any
descriptor of the file, which h5py does (measured: a second process then gets the lock).
"""

from __future__ import annotations

import errno
import os
import socket
import stat
import time
from pathlib import Path

__all__ = [
    "FileLock",
    "FileLockedError",
    "acquire",
    "identity_dir",
    "is_locked",
    "lock_path",
    "symlink_loop",
]

try:  # POSIX; elsewhere only the O_EXCL sidecar is used
    import fcntl
except ImportError:  # pragma: no cover - not on Linux
    fcntl = None  # type: ignore[assignment]

# errno values meaning "this filesystem does not do flock": fall back to O_EXCL
_NO_FLOCK = {errno.ENOLCK, errno.ENOSYS, errno.EOPNOTSUPP, errno.EINVAL}


class FileLockedError(BlockingIOError):
    """Another process is writing the file (a user error: wait, or write elsewhere)."""

    def __str__(self) -> str:
        return str(self.strerror)


def symlink_loop(path: str | Path) -> Path | None:
    """The first part of ``path`` (a folder on the way, or the file itself) that the
    system cannot resolve for symbolic links leading round in a loop (``ELOOP``: a link to
    itself, two links to each other, or more than 40 links in a row), None if none does.

    ``Path.exists`` says False for such a part, as for a missing one: ``--out loop/x.h5``
    under a link ``loop -> loop`` was then reported as "cannot write in <parent> (File
    exists)", and ``Path.resolve`` raised RuntimeError.
    """
    parts = Path(path).absolute().parts
    for i in range(1, len(parts) + 1):
        q = Path(*parts[:i])
        try:
            os.stat(q)
        except OSError as exc:
            # past a part that is missing (or not a folder) nothing more exists
            return q if exc.errno == errno.ELOOP else None
    return None


def lock_path(path: str | Path) -> Path:
    """The sidecar lock file of ``path``: ``<path>.lock`` beside the file itself.

    A symbolic link is followed (to its final target, which need not exist yet): a link
    and its target are one file, and must take one lock (through ``link.h5`` a second
    writer took ``link.h5.lock`` and wrote into ``target.h5`` beside a live run, and with
    HDF5's own locking off the file was left unreadable).  A hard link is another name
    of the file and is not seen."""
    loop = symlink_loop(path)
    if loop is not None:  # realpath leaves such a link as it is: no file to take a lock on
        raise OSError(errno.ELOOP, f"{loop} is a symbolic link loop", str(path))
    p = Path(os.path.realpath(path))
    return p.with_name(p.name + ".lock")


def _holder_text(fd: int) -> str:
    try:
        return os.pread(fd, 200, 0).split(b"\n", 1)[0].decode(errors="replace").strip()
    except OSError:
        return ""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _refuse(target: Path, sidecar: Path, holder: str, how: str) -> FileLockedError:
    who = f" (held by process {holder})" if holder else ""
    return FileLockedError(
        errno.EWOULDBLOCK,
        f"{target} is being written by another process{who}: wait for it to finish, or "
        f"write to another file{how}",
        str(sidecar),
    )


def identity_dir() -> Path | None:
    """The folder of this user's identity locks (module docstring), made if missing; None
    if it cannot be used (then only the path's lock is taken).  It must be a folder of this
    user that nobody else can write (a name in a shared folder could be planted)."""
    env = os.environ.get("CABLELOOP_LOCK_DIR")
    if env:
        folder = Path(env)
    elif os.environ.get("XDG_RUNTIME_DIR") and os.path.isdir(os.environ["XDG_RUNTIME_DIR"]):
        folder = Path(os.environ["XDG_RUNTIME_DIR"]) / "cableloop-locks"
    else:
        folder = Path("/tmp") / f"cableloop-locks-{os.geteuid()}"
    try:
        folder.mkdir(mode=0o700, parents=bool(env), exist_ok=True)
        st = os.lstat(folder)
    except OSError:
        return None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.geteuid() or st.st_mode & 0o022:
        return None
    return folder


def _identity_path(st: os.stat_result) -> Path | None:
    folder = identity_dir()
    if folder is None:
        return None
    host = "".join(c if c.isalnum() or c in ".-" else "_" for c in socket.gethostname())
    return folder / f"{host}-dev{st.st_dev:x}-ino{st.st_ino}.lock"


def _lock_identity(sidecar: Path, text: bytes) -> int | None:
    """``flock`` the identity sidecar ``sidecar`` (the path sidecar's protocol); its fd, or
    None if this folder cannot take a lock.  Raises ``BlockingIOError`` (with the holder's
    text as ``filename``) if another open file holds it."""
    for _ in range(100):  # retried only when the sidecar was replaced meanwhile
        try:
            fd = os.open(sidecar, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                held = os.pread(fd, 4096, 0).decode(errors="replace")
            except OSError:
                held = ""
            os.close(fd)
            raise BlockingIOError(errno.EWOULDBLOCK, "held", held) from None
        except OSError:
            os.close(fd)
            return None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(sidecar))
        except FileNotFoundError:
            same = False
        if not same:  # its holder deleted it after we opened it
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.pwrite(fd, text, 0)
        return fd
    return None  # pragma: no cover - a sidecar replaced 100 times in a row


class FileLock:
    """An exclusive lock on ``<target>.lock``; see the module docstring.

    Use :func:`acquire` (re-entrant within a process) rather than the constructor.
    """

    def __init__(self, target: Path) -> None:
        self.target = target
        self.path = lock_path(target)
        self.fd = -1
        self.mode = ""  # "flock" or "excl"
        self.count = 0
        self._reserved = 0
        # the identity lock: the fd of its sidecar, the sidecar and the (dev, ino) it locks
        self._id_fd, self._id_path, self._id_key = -1, None, None

    # -- taking and dropping ------------------------------------------------------
    def _acquire(self) -> None:
        holder = f"{os.getpid()} on {socket.gethostname()}\n".encode()
        if fcntl is not None:
            for _ in range(100):  # retried only when the sidecar was replaced meanwhile
                try:
                    fd, created = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644), 1
                except FileExistsError:
                    fd, created = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644), 0
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    text = _holder_text(fd)
                    os.close(fd)
                    raise _refuse(self.target, self.path, text, "") from None
                except OSError as exc:
                    os.close(fd)
                    if exc.errno in _NO_FLOCK:
                        if created:  # ours, empty: the O_EXCL sidecar below takes its place
                            self.path.unlink(missing_ok=True)
                        break
                    raise
                try:
                    same = os.path.samestat(os.fstat(fd), os.stat(self.path))
                except FileNotFoundError:
                    same = False
                if not same:  # the holder before us deleted it after we opened it
                    os.close(fd)
                    continue
                os.ftruncate(fd, 0)
                os.pwrite(fd, holder, 0)
                self.fd, self.mode = fd, "flock"
                return
            else:  # pragma: no cover - a sidecar replaced 100 times in a row
                raise _refuse(self.target, self.path, "", "")
        for attempt in range(2):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                text = ""
                try:
                    text = self.path.read_text(errors="replace").split("\n", 1)[0].strip()
                except OSError:
                    pass
                pid, _, host = text.partition(" on ")
                stale = host == socket.gethostname() and pid.isdigit() and not _pid_alive(int(pid))
                try:  # empty and old: a holder that died between creating and writing it
                    age = time.time() - self.path.stat().st_mtime
                    stale = stale or (not text and age > _EMPTY_STALE)
                except FileNotFoundError:
                    stale = True
                if stale and attempt == 0:
                    self.path.unlink(missing_ok=True)
                    continue
                raise _refuse(
                    self.target,
                    self.path,
                    text,
                    f" (if no process is writing it, delete {self.path})",
                ) from None
            os.write(fd, holder + _EXCL_MARK)
            self.fd, self.mode = fd, "excl"
            return

    def cover(self) -> None:
        """Lock the identity (device and inode) of the file now at the target's path, if
        there is one and it is not the identity already locked (module docstring): call it
        once a writer has created the file.

        Raises :class:`FileLockedError` naming the holder and the name it writes through
        if another process (or another lock of this one) writes that file."""
        if fcntl is None:
            return
        try:
            st = os.stat(self.target)
        except OSError:
            return  # no file yet: the path's lock covers its creation
        key = (st.st_dev, st.st_ino)
        if key == self._id_key:
            return
        sidecar = _identity_path(st)
        if sidecar is None:
            return
        text = f"{os.getpid()} on {socket.gethostname()}\n{os.path.realpath(self.target)}\n"
        try:
            fd = _lock_identity(sidecar, text.encode())
        except BlockingIOError as exc:
            holder, _, name = str(exc.filename or "").partition("\n")
            name = name.strip()
            via = f", through {name}" if name else ""
            who = f" (held by process {holder.strip()}{via})" if holder.strip() else ""
            raise FileLockedError(
                errno.EWOULDBLOCK,
                f"{self.target} is being written by another process{who}: the same file "
                "under another name (a hard link); wait for it to finish, or write to "
                "another file",
                str(sidecar),
            ) from None
        if fd is None:
            return
        self._drop_identity()  # a file replaced under the path: its old identity is free
        self._id_fd, self._id_path, self._id_key = fd, sidecar, key

    def _drop_identity(self) -> None:
        if self._id_fd < 0:
            return
        try:
            self._id_path.unlink(missing_ok=True)  # while still holding it
        except OSError:
            pass
        try:
            os.close(self._id_fd)
        except OSError:
            pass
        self._id_fd, self._id_path, self._id_key = -1, None, None

    def release(self) -> None:
        """Drop one hold; the last one deletes the sidecars and frees the lock."""
        if self.count <= 0:
            return
        self.count -= 1
        if self.count:
            return
        self._drop()

    def _drop(self) -> None:
        if _HELD.get(_key(self.target)) is self:
            del _HELD[_key(self.target)]
        self._drop_identity()
        try:
            self.path.unlink(missing_ok=True)  # while still holding it (module docstring)
        except OSError:
            pass
        try:
            os.close(self.fd)
        except OSError:
            pass
        self.fd, self._reserved = -1, 0

    # -- the disk-space reserve ---------------------------------------------------
    def reserve(self, nbytes: int) -> None:
        """Grow the sidecar to hold ``nbytes`` of allocated disk space (after the holder
        line, which has the first ``_HEAD`` bytes).

        Raises ``OSError`` (ENOSPC) if the disk cannot give them: the disk is full.
        """
        if nbytes <= self._reserved or self.fd < 0:
            return
        size = _HEAD + nbytes
        try:
            os.posix_fallocate(self.fd, 0, size)
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
            self._write_zeros(size)
        except AttributeError:  # pragma: no cover - no posix_fallocate on this platform
            self._write_zeros(size)
        self._reserved = nbytes

    def _write_zeros(self, size: int) -> None:
        pos = max(os.fstat(self.fd).st_size, _HEAD)
        block = b"\0" * (1 << 20)
        while pos < size:
            pos += os.pwrite(self.fd, block[: size - pos], pos)

    def free_reserve(self) -> None:
        """Give the reserved space back to the filesystem (keeps the lock)."""
        if self.fd >= 0 and self._reserved:
            try:
                os.ftruncate(self.fd, _HEAD)
            except OSError:
                pass
            self._reserved = 0

    def __enter__(self) -> FileLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


_HELD: dict[str, FileLock] = {}
_HEAD = 256  # bytes of the sidecar kept for the holder line
_EMPTY_STALE = 10.0  # s: an O_EXCL sidecar still empty after this has no live holder
_EXCL_MARK = b"excl\n"  # second line of an O_EXCL sidecar (no flock is held on it)


def _key(target: Path) -> str:
    return os.path.realpath(target)


def acquire(target: str | Path) -> FileLock:
    """Lock ``target`` for writing (re-entrant in this process); release with
    :meth:`FileLock.release` or use as a context manager.

    Raises :class:`FileLockedError` if another process holds it, ``OSError`` if the
    sidecar cannot be created (a read-only folder, say).
    """
    target = Path(target)
    lock = _HELD.get(_key(target))
    if lock is None or lock.count == 0:
        lock = FileLock(target)
        lock._acquire()
        try:
            lock.cover()
        except BaseException:
            lock._drop()
            raise
        _HELD[_key(target)] = lock
    else:
        lock.cover()  # the file may have been replaced since (a study deletes its output)
    lock.count += 1
    return lock


def _proc_locks_hold(st: os.stat_result) -> bool | None:
    """Does /proc/locks list a lock on the file of ``st``?  None if it cannot be read
    (not Linux).  Reading it takes no lock, so it cannot get in a writer's way."""
    key = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks") as fh:
            return any(key in line.split() and "->" not in line for line in fh)
    except OSError:
        return None


def is_locked(target: str | Path, *, probe: bool = False) -> bool:
    """Does a process (this one or another) hold the lock of ``target`` now?

    A run whose status says ``running`` but whose file nobody holds was abandoned: its
    process was killed (SIGKILL, a lost node) before it could say so.  On Linux the
    locks of this host come from /proc/locks, which takes no lock and so cannot get in
    the way of a writer that starts at that moment.  A sidecar of another host counts as
    held unless ``probe``: then a shared ``flock`` is taken and dropped on it (for a file
    no writer can be starting on, such as a lost worker's case).
    """
    target = Path(target)
    held = _HELD.get(_key(target))
    if held is not None and held.count > 0:
        return True
    return _path_locked(target, probe) or _identity_locked(target)


def _identity_locked(target: Path) -> bool:
    """Does a process hold the identity lock of the file at ``target`` (written through
    another name, a hard link)?  Only this user's locks are seen (module docstring)."""
    if fcntl is None:
        return False
    try:
        sidecar = _identity_path(os.stat(target))
        fd = os.open(sidecar, os.O_RDONLY | os.O_NOFOLLOW) if sidecar is not None else -1
    except OSError:
        return False
    if fd < 0:
        return False
    try:
        listed = _proc_locks_hold(os.fstat(fd))
        return listed if listed is not None else _probe(fd)
    finally:
        os.close(fd)


def _path_locked(target: Path, probe: bool) -> bool:
    sidecar = lock_path(target)
    try:
        fd = os.open(sidecar, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        st = os.fstat(fd)
        listed = _proc_locks_hold(st)
        if listed:
            return True
        pid, _, host = _holder_text(fd).partition(" on ")
        if not pid:  # a writer between creating the sidecar and writing its line
            return time.time() - st.st_mtime < _EMPTY_STALE
        excl = _EXCL_MARK in os.pread(fd, 2 * _HEAD, 0)
        if host != socket.gethostname() or not pid.isdigit():
            # another host's holder: /proc/locks here does not show its lock
            return excl or not probe or fcntl is None or _probe(fd)
        if listed is None and fcntl is not None and _probe(fd):  # no /proc/locks
            return True
        # not flocked: the holder is gone, or holds an O_EXCL sidecar while it lives
        return _pid_alive(int(pid))
    finally:
        os.close(fd)


def _probe(fd: int) -> bool:
    """True if another open file holds a flock on ``fd``'s file (takes and drops a
    shared lock: a writer starting at that instant would be refused once)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError as exc:
        if exc.errno in _NO_FLOCK:
            return False
        raise
    fcntl.flock(fd, fcntl.LOCK_UN)
    return False
