"""Writing outputs safely: complete or absent, and never replacing what it must not.

The rules every command follows (docs/reliability.md, "Outputs"):

* An output is written under a temporary name beside its final name,
  ``.NAME.replay-PID-XXXXXXXX.SUFFIX``, and moved to the final name only when complete
  (:func:`atomic_output`, the video writers, :func:`commit_all` for sets of files).
* The move never replaces what was not meant to be replaced. Without ``overwrite`` it
  fails if anything has appeared under the final name meanwhile: Linux's
  ``renameat2(RENAME_NOREPLACE)``; where a file system lacks it, a hard link and an
  unlink; where it has no hard links either, an exclusive-create placeholder that the
  rename then replaces. With ``overwrite`` it replaces only a regular file, never a
  FIFO, a device, a socket, a folder or a symbolic link.
* Temporaries carry the id of the process writing them. One whose process is gone (a
  ``kill -9``, a power cut) is stale: :func:`prepare_output` removes those of the same
  output before writing it again, and returns their names so the caller can say so.
* Folders: a file output's folder must exist; a folder output (PNG frames, one BVH per
  agent, golden images) is created when missing if its parent exists. Nothing else is.
* Interrupts (within :func:`handling_signals`: SIGINT, SIGTERM and SIGHUP, each unless
  it was ignored when the program started) raise :class:`Interrupted` before the commit,
  so nothing is written; once the commit has begun they are held, so a complete output
  is never reported as interrupted. An interrupt a library swallowed (trimesh wraps its
  optional imports in ``except BaseException``) is remembered: :func:`check_interrupt`
  and the commit act on it.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import re
import secrets
import shutil
import signal
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path

from replay.errors import OutputError, place

_TEMPORARY = re.compile(r"^\.(?P<stem>.+)\.replay-(?P<pid>\d+)-[0-9a-f]{8}(?P<suffix>.*)$")
PARTIAL = "partial"  # stem of the temporary folder inside a folder output


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived (``signum`` says which)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _Signals:
    """What the handler knows: whether it is installed, what arrived, whether to hold it."""

    installed = False
    pending: int | None = None  # first signal received
    hold = False  # True from the start of a commit: signals are noted, not raised
    committed = False


def _on_signal(signum, frame) -> None:
    if _Signals.pending is None:
        _Signals.pending = signum
    if not _Signals.hold:
        raise Interrupted(signum)


@contextlib.contextmanager
def handling_signals(early: Iterable[int] = ()) -> Iterator[None]:
    """Within the block SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (so the
    writers' clean-up runs for each alike) and are held once a commit begins.

    A signal that was ignored when the block began stays ignored: a background job
    started with SIGINT ignored (POSIX shells do that for ``cmd &``) is not meant to
    see the terminal's Ctrl-C, and ``nohup`` ignores SIGHUP. ``early``: signals that
    arrived before (noted by ``replay.__main__`` during start-up); the first is pending.
    """
    wanted = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]
    previous = {s: signal.getsignal(s) for s in wanted}
    early = list(early)
    _Signals.pending = early[0] if early else None
    _Signals.hold, _Signals.committed = False, False
    try:
        for s, handler in previous.items():
            if handler is not signal.SIG_IGN:
                signal.signal(s, _on_signal)
        _Signals.installed = True
        yield
    finally:
        _Signals.installed = False
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


def interrupt_pending() -> int | None:
    """The signal that arrived (and was not acted on yet), or None."""
    return _Signals.pending if _Signals.installed else None


def committed() -> bool:
    """Whether an output has been committed since :func:`handling_signals` began."""
    return _Signals.installed and _Signals.committed


def check_interrupt() -> None:
    """Raise :class:`Interrupted` if a signal arrived that something swallowed."""
    if _Signals.installed and _Signals.pending is not None and not _Signals.hold:
        raise Interrupted(_Signals.pending)


@contextlib.contextmanager
def commit_section() -> Iterator[None]:
    """The point of no return: a pending interrupt stops here, later ones are held.

    Within handled signals, once the block has run the output is complete and stays
    so: signals remain held until :func:`handling_signals` ends, and the program
    reports success. Outside :func:`handling_signals` the block just runs.
    """
    if not _Signals.installed:
        yield
        return
    _Signals.hold = True
    if _Signals.pending is not None and not _Signals.committed:
        _Signals.hold = False
        raise Interrupted(_Signals.pending)
    try:
        yield
    except BaseException:
        _Signals.hold = _Signals.committed  # an earlier commit stays complete
        raise
    _Signals.committed = True


# ---------------------------------------------------------------- temporary names
def temporary_name(path: str | os.PathLike[str], suffix: str = "") -> Path:
    """``dir/.NAME.replay-PID-XXXXXXXX{suffix}`` beside ``path`` (not created)."""
    path = Path(path)
    return path.parent / f".{path.name}.replay-{os.getpid()}-{secrets.token_hex(4)}{suffix}"


def temporary_file(path: str | os.PathLike[str], suffix: str = ".tmp") -> Path:
    """A new empty temporary file beside ``path``, with the permissions ``open(path, 'w')``
    would give it (``tempfile.mkstemp`` makes them owner-only)."""
    while True:
        tmp = temporary_name(path, suffix)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def temporary_folder(folder: str | os.PathLike[str]) -> Path:
    """A new temporary folder inside ``folder`` (a folder output), for its files."""
    while True:
        tmp = temporary_name(Path(folder) / PARTIAL)
        try:
            tmp.mkdir()
        except FileExistsError:
            continue
        return tmp


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def stale_temporaries(path: str | os.PathLike[str], *, folder: bool = False) -> list[Path]:
    """Temporaries of ``path`` left by replay processes that no longer run.

    For a file, ``.NAME.replay-PID-*`` beside it; for a folder output, the temporary
    folders inside it.
    """
    path = Path(path)
    where, stem = (path, PARTIAL) if folder else (path.parent, path.name)
    try:
        entries = list(where.iterdir())
    except OSError:
        return []
    stale = []
    for entry in entries:
        m = _TEMPORARY.match(entry.name)
        if m and m["stem"] == stem and not _alive(int(m["pid"])):
            stale.append(entry)
    return sorted(stale)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


# ------------------------------------------------------------------ checking
def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None


def require_replaceable(path: str | os.PathLike[str]) -> None:
    """Raise ``OutputError`` unless ``path`` is absent or a regular file."""
    path = Path(path)
    st = _lstat(path)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputError(
            f"{place(path)}: is {_kind(st.st_mode)}; replay only ever replaces regular files"
        )


def prepare_output(
    path: str | os.PathLike[str],
    *,
    overwrite: bool,
    folder: bool = False,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> list[Path]:
    """Check, before any work, that ``path`` can be written; clear its stale temporaries.

    A file output: its folder must exist and be writable; an existing output must be a
    regular file and is refused without ``overwrite``; it must not be one of ``inputs``.
    A folder output: its parent must exist; if it exists it must be a folder, and
    without ``overwrite`` an empty one.

    Returns the stale temporaries removed (see :func:`stale_temporaries`).
    """
    path = Path(path)
    for other in inputs:
        if Path(other).exists() and path.exists() and Path(other).resolve() == path.resolve():
            raise OutputError(f"{place(path)}: the output is an input file; choose another -o")
    parent = path.parent
    if not parent.is_dir():
        raise OutputError(f"{place(path)}: folder {parent} does not exist; create it first")
    st = _lstat(path)
    if folder:
        if st is not None and not stat.S_ISDIR(os.stat(path).st_mode):
            raise OutputError(f"{place(path)}: is {_kind(st.st_mode)}; expected a folder")
        if st is not None and not overwrite and any(path.iterdir()):
            raise OutputError(f"{place(path)}: folder is not empty; pass --force to write into it")
    elif st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{place(path)}: is a folder; expected a file name")
        require_replaceable(path)
        if not overwrite:
            raise OutputError(f"{place(path)}: exists; pass --force to replace it")
    target = path if folder and st is not None else parent
    if not os.access(target, os.W_OK | os.X_OK):
        raise OutputError(f"{place(path)}: cannot write into {target} (permission denied)")
    stale = stale_temporaries(path, folder=folder and st is not None)
    for entry in stale:
        _remove(entry)
    return stale


def make_folder(path: str | os.PathLike[str]) -> bool:
    """Create the folder output ``path`` if missing (not its parents); True if created."""
    path = Path(path)
    try:
        path.mkdir()
    except FileExistsError:
        if not path.is_dir():
            raise OutputError(f"{place(path)}: is a file; expected a folder") from None
        return False
    except FileNotFoundError:
        raise OutputError(
            f"{place(path)}: folder {path.parent} does not exist; create it first"
        ) from None
    return True


# ------------------------------------------------------------------ committing
_RENAME_NOREPLACE = 1
_AT_FDCWD = -100


@functools.cache
def _renameat2():
    """libc's ``renameat2`` (glibc 2.28+), or None where there is none."""
    import ctypes  # here, not at start-up: ctypes.util imports subprocess, locale, re ...
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_UNSUPPORTED = {errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP}


def _rename_noreplace(src: Path, dst: Path) -> bool:
    """Atomic rename that fails if ``dst`` exists; False where the system cannot."""
    renameat2 = _renameat2()
    if renameat2 is None:
        return False
    if renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE):
        import ctypes

        code = ctypes.get_errno()
        if code in _UNSUPPORTED:
            return False
        raise OSError(code, os.strerror(code), str(dst))
    return True


def _link_noreplace(src: Path, dst: Path) -> bool:
    """Hard link then unlink; False where the file system has no hard links."""
    try:
        os.link(src, dst)
    except OSError as err:
        if err.errno in _UNSUPPORTED | {errno.EPERM, errno.EXDEV, errno.EMLINK}:
            return False
        raise
    os.unlink(src)
    return True


def _placeholder_noreplace(src: Path, dst: Path) -> None:
    """Claim ``dst`` with an exclusive create, then rename over the placeholder."""
    os.close(os.open(dst, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    os.replace(src, dst)


def move(src: str | os.PathLike[str], dst: str | os.PathLike[str], *, overwrite: bool) -> None:
    """Move the finished temporary ``src`` to ``dst`` (see the module docstring).

    Raises ``OutputError`` when ``dst`` appeared meanwhile (without ``overwrite``) or
    is not a regular file (with it).
    """
    src, dst = Path(src), Path(dst)
    if overwrite:
        require_replaceable(dst)
        os.replace(src, dst)
        return
    try:
        if not _rename_noreplace(src, dst) and not _link_noreplace(src, dst):
            _placeholder_noreplace(src, dst)
    except FileExistsError:
        raise OutputError(
            f"{place(dst)}: appeared while this output was being written; it was left "
            "alone and the new output discarded (pass --force to replace it)"
        ) from None


def commit(src: str | os.PathLike[str], dst: str | os.PathLike[str], *, overwrite: bool) -> None:
    """:func:`move` as the point of no return (:func:`commit_section`)."""
    with commit_section():
        move(src, dst, overwrite=overwrite)


def commit_all(pairs: Iterable[tuple[Path, Path]], *, overwrite: bool) -> list[Path]:
    """Move several finished temporaries to their names, all or none.

    If one move fails, the files already moved by this call are removed again (they
    are new: without ``overwrite`` nothing was under their names) and the error raised.
    Returns the final names.
    """
    done: list[Path] = []
    with commit_section():
        try:
            for src, dst in pairs:
                move(src, dst, overwrite=overwrite)
                done.append(Path(dst))
        except BaseException:
            if not overwrite:
                for path in done:
                    path.unlink(missing_ok=True)
            raise
    return done


@contextlib.contextmanager
def atomic_output(
    path: str | os.PathLike[str], *, suffix: str = ".tmp", overwrite: bool = True
) -> Iterator[Path]:
    """Context manager yielding a temporary path to write; moved to ``path`` on success.

    Without ``overwrite`` the move fails (``OutputError``) if ``path`` exists by then;
    with it, it replaces a regular file only. Raises OSError (from the file system)
    when the folder is missing or not writable.
    """
    path = Path(path)
    tmp = temporary_file(path, suffix)
    try:
        yield tmp
        commit(tmp, path, overwrite=overwrite)
    finally:
        if tmp.exists():
            tmp.unlink()
