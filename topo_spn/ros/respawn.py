"""Warm respawn: a parent process that has done the imports forks the node again when it dies.

A node started afresh after a crash (a launch file's ``respawn``, systemd) cannot answer
its latched map sooner than its imports allow: the interpreter, torch, rclpy and the models
take 1.4–2.4 s before any ROS work (docs/design.md, "Restarts"; a fresh process answered
1.46–1.61 s after its start). Here a parent does those imports once and forks the node
as a child; when the child dies (SIGKILL, the OOM killer, a crash), the parent forks the
next one at once, and it starts from the imported state. The parent never starts rclpy or
runs torch: it holds no DDS participant and no threads, so forking it is safe.

Each child asks the kernel to send it SIGTERM when the parent dies, and starts its own
process group, so that Ctrl-C in a terminal reaches the parent alone, which passes SIGINT
and SIGTERM on to the child and ends once the child has. A child that exits by itself
ends the parent with its exit status: 0 (shut down) and 2 (refused its parameters) are
answers, not crashes. A child that dies again within ``QUICK_DEATH_S`` of its start, more
than ``QUICK_DEATHS`` times in a row, is a crash loop: the parent gives up with exit code 1
rather than fork for ever.

Nothing here uses ROS: it is tested with plain child functions (``test/ros/test_respawn.py``).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from types import FrameType

RESPAWN_FLAG = "--respawn"
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}  # passed on to the child, and end the respawning
QUICK_DEATH_S = 2.0  # a child dying this soon after its start counts towards a crash loop
QUICK_DEATHS = 5  # how many such deaths in a row end the respawning
PR_SET_PDEATHSIG = 1  # prctl option (Linux): signal this process when its parent dies


def respawning(run: Callable[[], int], program: str, log: Callable[[str], None] | None = None) -> int:
    """Run ``run`` (returns an exit code) in a forked child, again and again while the child
    dies of a signal or an unexpected exit code; returns the exit code the parent should
    end with (see the module docstring). ``log`` gets one line per respawn (default:
    standard error)."""
    say = log or (lambda line: print(line, file=sys.stderr, flush=True))
    stopping: list[int] = []
    child = 0

    def pass_on(signum: int, _frame: FrameType | None) -> None:
        stopping.append(signum)
        if child:
            with contextlib.suppress(ProcessLookupError):  # reaped a moment ago
                os.kill(child, signum)

    previous = {signum: signal.signal(signum, pass_on) for signum in STOP_SIGNALS}
    quick_deaths = 0
    try:
        while not stopping:
            started = time.monotonic()
            signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)  # none lands between fork and the handlers' reset
            parent = os.getpid()
            child = os.fork()
            if child == 0:
                _become_child(previous, parent)
                os._exit(_exit_code(run))
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
            status = _wait(child)
            child = 0
            if stopping:
                return os.waitstatus_to_exitcode(status) if os.WIFEXITED(status) else 0
            if os.WIFEXITED(status) and os.WEXITSTATUS(status) in (0, 2):
                return os.WEXITSTATUS(status)
            quick_deaths = quick_deaths + 1 if time.monotonic() - started < QUICK_DEATH_S else 0
            if quick_deaths > QUICK_DEATHS:
                say(f"{program}: the node died {quick_deaths} times in a row within {QUICK_DEATH_S:.0f} s of starting; giving up")
                return 1
            say(f"{program}: the node process {_how_it_ended(status)}; starting it again")
        return 0
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def take_flag(args: list[str], flag: str) -> tuple[bool, list[str]]:
    """Whether the program's own arguments (``args[1:]`` before ``--ros-args``) hold ``flag``,
    and ``args`` without it (so rclpy never sees it)."""
    own = args.index("--ros-args") if "--ros-args" in args else len(args)
    found = flag in args[1:own]
    return found, [a for i, a in enumerate(args) if not (0 < i < own and a == flag)]


def child_processes(pid: int, timeout_s: float = 10.0) -> list[int]:
    """The live children of process ``pid`` (Linux ``/proc``): a respawning parent's node,
    once it has one again (waits up to ``timeout_s``; a zombie not yet reaped does not
    count). For tools and tests that stop or kill the node, not its parent."""
    deadline = time.monotonic() + timeout_s
    while True:
        listed = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        alive = [int(child) for child in listed if is_alive(int(child))]
        if alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.001)


def is_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux ``/proc``)."""
    try:
        return "\nState:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False


def _exit_code(run: Callable[[], int]) -> int:
    """What the child exits with: ``run``'s code, a ``sys.exit`` code, or 1 after printing
    the traceback of anything else it raised (``os._exit`` prints nothing by itself)."""
    try:
        return run()
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        traceback.print_exc()
        return 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()


def _become_child(handlers: dict[int, object], parent: int) -> None:
    """In the forked child: the signal handlers the program had (then the stop signals the
    parent blocked around the fork are delivered to them), its own process group, and
    SIGTERM when the parent dies (Linux; elsewhere an orphan runs on until stopped)."""
    for signum, handler in handlers.items():
        signal.signal(signum, handler)  # type: ignore[arg-type]
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    os.setpgid(0, 0)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)


def _wait(pid: int) -> int:
    """The wait status of child ``pid`` (0 if it is gone already). A stop signal does not
    end the wait: its handler returns, and Python retries the call (PEP 475)."""
    try:
        return os.waitpid(pid, 0)[1]
    except ChildProcessError:
        return 0


def _how_it_ended(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"was killed by {signal.Signals(os.WTERMSIG(status)).name}"
    return f"exited with code {os.WEXITSTATUS(status)}"
