"""Which open store owns a ``running`` row, and whether that owner is gone.

Every run and sweep row that is ``running`` or ``queued`` names its owner: the store instance
that set it going, as ``host:pid:start:instance`` (``start`` is the process's start time in
clock ticks since boot, from ``/proc/PID/stat``, so a pid the system has given to a new
process does not pass for the old one). Opening a store marks ``interrupted`` only the rows
whose owner is gone:

- a row of this process whose store instance was closed (or garbage-collected);
- a row of another process on this host that is no longer running (or whose pid is now a
  different process);
- a row with no owner (written before owners were recorded), as before.

A row owned by a live process, such as a sweep client still going on the same database, is
left as it is. A row owned on another host cannot be checked from here and is left too; that
host's next opening of the store marks it if its owner died. Without ``/proc`` (not Linux) a
pid that exists counts as alive; on Windows, where no cheap check exists, another process's
rows count as gone (the behaviour before owners were recorded).
"""

from __future__ import annotations

import os
import socket
import sys
import uuid
import weakref

#: the owner tokens of the stores open in this process (a closed store's token is removed)
_OPEN_HERE: set[str] = set()


def process_start(pid: int) -> str | None:
    """The start time of process ``pid`` (clock ticks since boot), "" when the system does
    not say (no /proc), None when there is no such process."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read().decode("ascii", "replace")
    except FileNotFoundError:
        return None if os.path.isdir("/proc/self") else _exists_without_proc(pid)
    except OSError:
        return ""
    # the command name (field 2) is in parentheses and may hold spaces: split after it
    fields = stat.rsplit(")", 1)[-1].split()
    return fields[19] if len(fields) > 19 else ""  # field 22, starttime


def _exists_without_proc(pid: int) -> str | None:
    if sys.platform == "win32":
        return None  # os.kill would terminate it: no check, counted as gone
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        return ""  # it exists, owned by another user
    return ""


def new_owner(holder: object) -> str:
    """A fresh owner token for the store ``holder``; it counts as live until ``release``
    (or until ``holder`` is garbage-collected)."""
    pid = os.getpid()
    token = f"{socket.gethostname()}:{pid}:{process_start(pid) or ''}:{uuid.uuid4().hex[:8]}"
    _OPEN_HERE.add(token)
    weakref.finalize(holder, _OPEN_HERE.discard, token)
    return token


def release(token: str) -> None:
    """The store owning ``token`` is closed: its rows that are still going are orphaned."""
    _OPEN_HERE.discard(token)


def owner_is_gone(token: str | None) -> bool:
    """Whether the owner of a running row has stopped (see the module docstring)."""
    if not token:
        return True
    try:
        host, pid_text, start, _instance = token.rsplit(":", 3)
        pid = int(pid_text)
    except ValueError:
        return True  # not a token this module wrote
    if host != socket.gethostname():
        return False  # cannot be checked from here
    now = process_start(pid)
    if pid == os.getpid() and start == (now or ""):
        return token not in _OPEN_HERE
    if now is None:
        return True
    return bool(start and now and now != start)  # the pid was reused by another process
