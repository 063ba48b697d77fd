"""Running a native importer in a forked child process.

Native importers (libcosim, Ecos, OMSimulator, the FMU Compliance Checker's libraries) log to the
process's file descriptors, and some of their errors end the process: a child keeps both away
from the caller, which gets the function's return value and the child's log, or
:class:`ChildFailed` with the log's tail.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import tempfile
import traceback


class ChildFailed(Exception):
    """A child run that raised, crashed or timed out; the message holds its log's tail."""


def in_child(function, *args, timeout: float):
    """``(function(*args), log)`` from a forked child with its stdout/stderr captured as ``log``."""
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    log = tempfile.TemporaryFile()
    sys.stdout.flush()
    sys.stderr.flush()

    def child():
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            sender.send(("ok", function(*args)))
        except BaseException as exc:  # everything goes to the parent
            sender.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))

    proc = ctx.Process(target=child, daemon=True)
    proc.start()
    sender.close()
    try:
        outcome = receiver.recv() if receiver.poll(timeout) else None
    except EOFError:  # the child died without sending (a crash in native code)
        outcome = None
    proc.join(10)
    if proc.is_alive():
        proc.kill()
        proc.join()
    log.seek(0)
    text = log.read().decode("utf-8", "replace")
    log.close()
    if outcome is None:
        raise ChildFailed(f"no result (exit code {proc.exitcode}, timeout {timeout:g} s); log:\n{text[-3000:]}")
    if outcome[0] != "ok":
        raise ChildFailed(f"{outcome[1]}\nlog:\n{text[-3000:]}")
    if proc.exitcode != 0:  # e.g. a crash while the child's objects are freed at its exit
        raise ChildFailed(f"the child exited with code {proc.exitcode} after its result; log:\n{text[-3000:]}")
    return outcome[1], text
