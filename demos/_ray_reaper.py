"""Stop what is left of a local Ray instance when the driver that started it dies.

Ray's GCS, raylet and workers share the fate of the driver that started them, but its
dashboard and runtime-env agents do not: a driver killed with SIGKILL leaves them running,
re-parented to PID 1. :func:`demos.generate.generate` therefore starts this module as a small
process beside a local instance: it reads the instance's session folder and the driver's pid
(never stopped) from its standard input, then
waits for end-of-file, which comes when the driver closes the pipe or dies, however it died;
it then stops every process of that session (SIGTERM, SIGKILL 5 s later) and exits.

Only the standard library: it must start in a fraction of a second.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path


def session_processes(session_dir: str, exclude: tuple[int, ...] = ()) -> list[int]:
    """Pids of live processes of a Ray session: those whose command line names
    ``session_dir`` or that hold a file under it open (Ray's agents rename their command
    line, ``ray::DashboardAgent``, but keep their log files there open)."""
    pids = []
    skip = {os.getpid(), *exclude}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) in skip:
            continue
        try:
            if (entry / "stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                continue
            if session_dir in (entry / "cmdline").read_bytes().decode(errors="replace"):
                pids.append(int(entry.name))
                continue
            for fd in (entry / "fd").iterdir():
                try:
                    if os.readlink(fd).startswith(session_dir):
                        pids.append(int(entry.name))
                        break
                except OSError:
                    pass
        except (OSError, IndexError):
            continue
    return pids


def stop_session(session_dir: str, grace: float = 5.0, exclude: tuple[int, ...] = ()) -> list[int]:
    """SIGTERM every process of the session, SIGKILL those left after ``grace`` [s]; returns
    the pids still alive after that (none, normally)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        left = session_processes(session_dir, exclude)
        for pid in left:
            try:
                os.kill(pid, sig)
            except OSError:
                pass
        deadline = time.monotonic() + grace
        while left and time.monotonic() < deadline:
            time.sleep(0.2)
            left = session_processes(session_dir, exclude)
        if not left:
            return []
    return left


def main() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (Ctrl-C reaches the whole process group)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    session_dir, _, driver = sys.stdin.readline().strip().partition("\t")
    sys.stdin.read()  # until the driver closes the pipe or dies
    if session_dir and Path("/proc").is_dir():
        stop_session(session_dir, exclude=(int(driver),) if driver.isdigit() else ())
    return 0


if __name__ == "__main__":
    sys.exit(main())
