"""What keeps a long sweep's checkpoint safe: one build per checkpoint directory, and a prompt stop.

- :class:`CheckpointLock`: a ``lock`` file in the checkpoint directory holding the builder's PID, locked
  with ``fcntl.lockf`` (the kernel drops the lock when its process dies, so a stale file of a dead
  PID is taken over with a note; forked worker processes do not inherit it).
- :class:`SweepSession`: one command's sweeps. SIGINT and SIGTERM raise :class:`StopRequested` in
  the main thread; the sweep kills its worker processes and the session prints one line saying how
  many chunks the checkpoint keeps, the exit status being 128 + the signal. Should the process not
  have ended :data:`GRACE_S` after the signal (the main thread in a C call that released the GIL but
  does not return, an exit hook joining a thread, a Dask client that does not close), a watchdog
  thread woken by the signal's wakeup byte ends it with the same line and status. Compiled code
  holding the GIL (numba's stepping) stops neither: it returns to Python at every window of steps,
  well within a second.

Only the standard library: the CLI sets this up before the sweep's heavy imports finish.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from shimmy_ros.errors import ShimmyError

__all__ = [
    "GRACE_S",
    "CheckpointBusyError",
    "CheckpointLock",
    "StopRequested",
    "SweepLostError",
    "SweepSession",
    "active_session",
    "chunk_files",
]

# From the signal to the watchdog's hard exit: well within the 5 s a supervisor (or a user) gives a
# stop, and ample for the clean exit (measured 0.5-1.2 s with local workers or Dask).
GRACE_S = 3.0
LOCK_NAME = "lock"
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequested(KeyboardInterrupt):
    """SIGINT or SIGTERM asked the command to stop (a KeyboardInterrupt: ``except Exception`` lets it by)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class CheckpointBusyError(ShimmyError, RuntimeError):
    """Another live build holds the checkpoint directory's lock."""


class SweepLostError(ShimmyError, RuntimeError):
    """A worker process or the Dask scheduler went away mid-sweep; the finished chunks are kept."""


def chunk_files(store: Path | None) -> int:
    """Return the number of finished chunk files in ``store`` (0 when it is None or absent)."""
    if store is None:
        return 0
    try:
        return sum(1 for n in os.listdir(store) if n.startswith("chunk_") and not n.endswith(".tmp.npz"))
    except OSError:
        return 0


class CheckpointLock:
    """The lock of one checkpoint directory (``DIR/lock``, holding the PID of the build that has it)."""

    def __init__(self, directory: str | os.PathLike[str], note: Callable[[str], None] | None = None):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self._note = note
        self._fd: int | None = None
        self._created = False

    def acquire(self) -> CheckpointLock:
        """Take the lock, creating the directory; raise CheckpointBusyError if a live build holds it."""
        self._created = not self.directory.exists()
        self.directory.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_pid(fd)
                # A file system without POSIX locks (errno other than "held"): the PID alone decides.
                unsupported = exc.errno not in (errno.EACCES, errno.EAGAIN)
                if not unsupported or _alive(holder):
                    os.close(fd)
                    self._remove_created_dir()
                    who = f"PID {holder}" if holder else "another process"
                    raise CheckpointBusyError(
                        f"the checkpoint {self.directory} is in use by another build ({who}); "
                        "wait for it to finish or stop it"
                    ) from None
            # The holder before us may have removed or replaced the file between our open and lock.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        old = _read_pid(fd)
        if old and old != os.getpid() and self._note is not None:
            self._note(f"note: took over the stale lock of PID {old} (no longer running) in {self.directory}")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file (if still ours) and the directory if this lock created it and it is empty."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                os.unlink(self.path)
        # Closing is what frees a POSIX lock: after the unlink, so no one locks a file about to vanish.
        os.close(fd)
        self._remove_created_dir()

    def _remove_created_dir(self) -> None:
        if self._created:
            with contextlib.suppress(OSError):  # not empty: it holds chunks to resume from
                self.directory.rmdir()

    def __enter__(self) -> CheckpointLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_pid(fd: int) -> int | None:
    # pread on our own descriptor: opening and closing the file again would drop a POSIX lock.
    try:
        return int(os.pread(fd, 32, 0).split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int | None) -> bool:
    if not pid or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


_ACTIVE: list[SweepSession] = []


def active_session() -> SweepSession | None:
    """Return the innermost running :class:`SweepSession`, or None (a sweep called from Python)."""
    return _ACTIVE[-1] if _ACTIVE else None


class SweepSession:
    """One command's sweeps: checkpoint lock, stop signals, chunk counts and the line that ends it.

    Use as a context manager around everything the command does with the checkpoint (sweep, writing
    the outputs, removing the checkpoint). It suppresses a stop (SIGINT/SIGTERM) and a
    :class:`SweepLostError`, printing one line each; :attr:`status` is then the exit status (128 + signal,
    or 1), else None.
    """

    def __init__(
        self,
        command: str,
        checkpoint_dir: str | os.PathLike[str] | None,
        log: Callable[[str], None],
    ):
        self.command = command
        self.checkpoint = Path(checkpoint_dir) if checkpoint_dir else None
        self.log = log
        self.status: int | None = None
        self.signum: int | None = None
        self.store: Path | None = None
        self.total: int | None = None
        self.done = False
        self._lock = CheckpointLock(self.checkpoint, note=log) if self.checkpoint else None
        self._stoppers: list[Callable[[], None]] = []
        self._deferred = 0
        self._pending: int | None = None
        self._previous: dict[int, object] = {}
        self._wake_r = self._wake_w = -1
        self._old_wakeup = -1
        self._finished = threading.Event()
        self._line_written = False

    # -- what the sweep tells the session ---------------------------------------------------------

    def holds(self, directory: str | os.PathLike[str]) -> bool:
        """Return True when this session holds the lock of ``directory``."""
        return self._lock is not None and Path(directory).resolve() == self.checkpoint.resolve()

    def track(self, store: Path | None, total: int) -> None:
        """Record the sweep's checkpoint store and its number of chunks (for the final line)."""
        self.store, self.total = store, total

    @contextlib.contextmanager
    def on_stop(self, stopper: Callable[[], None]) -> Iterator[None]:
        """Call ``stopper`` (e.g. kill worker processes) should the watchdog end the process meanwhile."""
        self._stoppers.append(stopper)
        try:
            yield
        finally:
            self._stoppers.remove(stopper)

    @contextlib.contextmanager
    def deferred_stop(self) -> Iterator[None]:
        """Hold a stop until the block ends (a chunk being written to the checkpoint is kept)."""
        self._deferred += 1
        try:
            yield
        finally:
            self._deferred -= 1
        if not self._deferred and self._pending is not None:
            signum, self._pending = self._pending, None
            raise StopRequested(signum)

    # -- context manager --------------------------------------------------------------------------

    def __enter__(self) -> SweepSession:
        if self._lock is not None:
            self._lock.acquire()
        try:
            self._install()
        except BaseException:
            if self._lock is not None:
                self._lock.release()
            raise
        _ACTIVE.append(self)
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        _ACTIVE.remove(self)
        stopped = self.signum is not None or isinstance(exc, KeyboardInterrupt)
        try:
            if stopped:
                self.signum = self.signum or signal.SIGINT  # a KeyboardInterrupt without our handler
                self._write_line(self.stopped_line())
                self.status = 128 + self.signum
            elif isinstance(exc, SweepLostError):
                self._write_line(f"shimmy {self.command}: error: {exc}")
                self.status = 1
        finally:
            self._uninstall(keep_watchdog=stopped)
            if self._lock is not None:
                self._lock.release()
        return self.status is not None

    def stopped_line(self) -> str:
        """Return the one line a stop prints: how many chunks the checkpoint keeps, how to resume."""
        head = f"shimmy {self.command}: interrupted"
        if self.done:
            return f"{head} after its outputs were written"
        if self.total is None:
            return f"{head} before any chunk was computed"
        kept = chunk_files(self.store)
        if not kept:
            return f"{head}; no chunk had finished (0 of {self.total}): the same command starts over"
        return (
            f"{head}; finished chunks are kept in {self.checkpoint} ({kept} of {self.total} chunks): "
            "the same command resumes"
        )

    # -- signals -----------------------------------------------------------------------------------

    def _install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return  # signals reach the main thread only; a sweep elsewhere runs without them
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._old_wakeup = signal.set_wakeup_fd(self._wake_w, warn_on_full_buffer=False)
        for sig in STOP_SIGNALS:
            # An ignored signal stays ignored, as Python itself leaves it (a background job's SIGINT).
            if signal.getsignal(sig) is not signal.SIG_IGN:
                self._previous[sig] = signal.signal(sig, self._handle)
        threading.Thread(target=self._watch, name="sweep-stop-watchdog", daemon=True).start()

    def _uninstall(self, keep_watchdog: bool) -> None:
        if self._wake_w < 0 or keep_watchdog:
            # Stopping: the handlers (which ignore a second stop) and the watchdog stay for the
            # interpreter's exit (atexit hooks joining threads).
            return
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        signal.set_wakeup_fd(self._old_wakeup)
        self._finished.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"\0")  # wakes the watchdog, which then closes the pipe

    def _handle(self, signum: int, frame) -> None:
        if self.signum is not None:
            return  # one stop is enough; a second Ctrl-C must not break the clean-up of the first
        self.signum = signum
        if self._deferred:
            self._pending = signum
            return
        raise StopRequested(signum)

    def _watch(self) -> None:
        try:
            while True:
                data = os.read(self._wake_r, 64)
                if self._finished.is_set() or not data:
                    return
                signum = next((b for b in data if b in STOP_SIGNALS), None)
                if signum is not None:
                    break
            if self._finished.wait(GRACE_S):
                return
            self._hard_exit(signum)
        finally:
            if self._finished.is_set():
                for fd in (self._wake_r, self._wake_w):
                    with contextlib.suppress(OSError):
                        os.close(fd)

    def _hard_exit(self, signum: int) -> None:
        """End the process from the watchdog thread: the main thread did not get there in time."""
        self.signum = self.signum or signum
        for stop in list(self._stoppers):
            with contextlib.suppress(Exception):
                stop()
        self._write_line(self.stopped_line())
        if self._lock is not None:
            self._lock.release()
        os._exit(128 + self.signum)

    def _write_line(self, line: str) -> None:
        if self._line_written:
            return
        self._line_written = True
        # os.write, not print: the main thread may hold sys.stderr's buffer lock (a progress bar).
        with contextlib.suppress(OSError):
            os.write(2, (line + "\n").encode())
