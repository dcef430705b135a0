"""Plumbing every runtime process shares: common flags, stop signals, logs, reports, recorder.

A process stops cleanly (its loop returns, its session closes) on SIGTERM, SIGINT, a `stop` from
the world, or when the process that started it is gone (no orphans even after a SIGKILL of launch).
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

from ir2swarm.config import Config, ConfigError, load_config
from ir2swarm.wire import check_run_id

_stop = threading.Event()
# Set by the Python-level signal handler, which must take no lock: it runs in the main thread
# between bytecodes, possibly while that thread holds the very lock (a second signal arriving while
# the first handler was starting a thread deadlocked here). The signal-watch thread, woken by the
# same signal through the wakeup fd, sets `_stop` and so arms the watchdog.
_signalled = False


def stop_requested() -> bool:
    return _signalled or _stop.is_set()


# A stopping process still alive this long after SIGTERM / SIGINT / its parent's death dumps
# every thread's stack to its log and exits hard: a hang in a final flush or session close must
# neither hold up `launch` until it kills (twice `runtime.grace`, 20 s) nor leave no trace.
HARD_EXIT_S = 8.0
_keep: list = []  # the signal socket pair, open for the process's life


def request_stop() -> None:
    """Stop this process (from any thread, never from a signal handler)."""
    _stop.set()


def _on_stop_signal(*_args) -> None:
    global _signalled
    _signalled = True


def _ignore_stop_signals() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _exit_if_stuck() -> None:
    _stop.wait()
    time.sleep(HARD_EXIT_S)
    import faulthandler

    print(f"{time.strftime('%H:%M:%S')} still running {HARD_EXIT_S:.0f} s after its stop (signal or parent gone); "
          "exiting hard. Where every thread was:", file=sys.stderr, flush=True)
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    os._exit(1)


def install_stop_handlers(parent_pid: int | None = None) -> None:
    """SIGTERM / SIGINT set the stop flag (the loop exits and closes its session); with
    `parent_pid`, so does the parent's death; a process that then hangs is ended hard."""
    threading.Thread(target=_exit_if_stuck, name="stop-watchdog", daemon=True).start()
    # interpreter shutdown puts back the default handlers: a late SIGTERM / SIGINT (launch's
    # follow-up to a Ctrl-C) would then turn a clean exit into death by signal
    atexit.register(_ignore_stop_signals)
    signal.signal(signal.SIGTERM, _on_stop_signal)
    signal.signal(signal.SIGINT, _on_stop_signal)
    # Python runs a signal handler in the main thread only, between bytecodes: while that thread is
    # inside a native call (a Zenoh or Rerun call that does not return) the stop would never be
    # seen. The C-level handler also writes the signal number to this socket, so a thread sees it.
    receiver, sender = socket.socketpair()
    sender.setblocking(False)
    signal.set_wakeup_fd(sender.fileno(), warn_on_full_buffer=False)
    _keep.extend([receiver, sender])

    def signal_watch() -> None:
        stops = {int(signal.SIGTERM), int(signal.SIGINT)}
        while data := receiver.recv(16):
            if stops & set(data):
                request_stop()

    threading.Thread(target=signal_watch, name="signal-watch", daemon=True).start()
    if parent_pid:
        def watch() -> None:
            while not _stop.wait(0.5):
                if os.getppid() != parent_pid:
                    request_stop()  # and, like a signal, ended hard if the exit then hangs

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def add_common_args(parser: argparse.ArgumentParser) -> None:
    from ir2swarm.cliargs import existing_file, non_negative_int, output_dir

    parser.add_argument("--connect", metavar="ENDPOINT", required=True, help="Zenoh router, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--run", metavar="ID", required=True, help="run id (the key space prefix ir2/<run>/...)")
    parser.add_argument("--config", metavar="YAML", type=existing_file,
                        help="preset; the same file for every process of a run (default: built-in values)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="run seed (= eval --seed; episode 0's seed is used)")
    parser.add_argument("--out", metavar="RUN_DIR", type=output_dir,
                        help="write this process's report (and recording) here (default: no report)")
    parser.add_argument("--secure", metavar="DIR|YAML", help="TLS + login with this process's credentials: a "
                        "directory made by launch --secure, or a YAML file with a security: section")


def credentials(args: argparse.Namespace):
    """This process's `security.Credentials` from --secure, or None (plain TCP)."""
    if not getattr(args, "secure", None):
        return None
    from ir2swarm.runtime.security import load_credentials

    return load_credentials(args.secure)


def load_run_config(args: argparse.Namespace, overrides: dict | None = None) -> Config:
    try:
        check_run_id(args.run)
    except ValueError as exc:
        raise ConfigError(f"--run: {exc}") from None
    return load_config(args.config, overrides)


def run_cli(main: Callable[[argparse.Namespace], int], parser: argparse.ArgumentParser, argv: list[str] | None,
            parent_pid: int | None = None) -> int:
    """Parse, install the stop handlers, run `main`; bad input exits 2 with one line."""
    from ir2swarm.maps import MapError

    args = parser.parse_args(argv)
    install_stop_handlers(parent_pid)
    try:
        return int(main(args) or 0)
    except (ConfigError, MapError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def log(role: str, msg: str) -> None:
    print(f"{time.strftime('%H:%M:%S')} {role}: {msg}", file=sys.stderr, flush=True)


def log_up(role: str) -> None:
    """One line when the process is ready (its token is up), with its start-up time."""
    try:
        import psutil

        since = f" {time.time() - psutil.Process().create_time():.1f} s after start"
    except Exception:
        since = ""
    log(role, f"up{since}")


def write_report(out: str | None, name: str, report: dict) -> None:
    if out:
        path = Path(out) / f"{name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(report, indent=1))
        tmp.replace(path)


class _NoRecorder:
    """Stands in for `ir2swarm.recording.Recorder` where Rerun logging is unavailable or off."""

    def __getattr__(self, name: str) -> Callable[..., None]:
        return lambda *a, **k: None


def make_recorder(run: str, role: str, out: str | None, live: bool = False, file_name: str | None = None) -> Any:
    """This process's recorder, writing RUN_DIR/<file_name or role>.rrd; a no-op without --out or recording.py."""
    if not out:
        return _NoRecorder()
    try:
        from ir2swarm.recording import Recorder
    except ImportError:
        return _NoRecorder()
    try:
        return Recorder(run, role, str(Path(out) / f"{file_name or role}.rrd"), live=live)
    except Exception as exc:  # a viewer that is not there must not stop the run
        log(role, f"recording off: {exc}")
        return _NoRecorder()


def child_entry(module: str, argv: list[str], log_path: str, parent_pid: int) -> None:
    """Target of a `spawn`ed child: log to `log_path`, run `module.main(argv)`, exit with its code.
    The child opens its own Zenoh session (nothing of the parent's survives into it)."""
    import importlib

    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = os.fdopen(1, "w", buffering=1, closefd=False)
    sys.stderr = os.fdopen(2, "w", buffering=1, closefd=False)
    import faulthandler

    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 PID`: every stack to the log
    code = importlib.import_module(module).main(argv, parent_pid=parent_pid)
    sys.stdout.flush()
    sys.stderr.flush()
    sys.exit(code)
