"""Progress of long design work across worker processes, and its saved steps.

A search or a calibration runs for minutes inside worker processes, where a progress bar of
their own would garble the terminal. Instead each unit of work (a cost evaluation of the
baseline rule's search, a tuning of the legacy calibration) adds one to a counter shared with
the parent (:func:`tick`), which shows one bar (:func:`watch`).

Saved steps (:class:`Checkpoint`): each finished step is appended at once to a JSONL file,
keyed on the digest of everything it was computed from, so that the same command run again
after a Ctrl-C or a crash takes the finished steps from the file and computes only the others.
A line whose key does not match (other inputs, other code) is ignored, never used.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing as mp
import os
import pathlib
import sys
from typing import Iterator

__all__ = ["tick", "counting", "init_counter", "watch", "bar_thread", "Checkpoint", "digest"]

_COUNTER = None  # a multiprocessing Value shared by the parent and its workers, or None


def init_counter(counter) -> None:
    """Use ``counter`` in this process (a worker initializer)."""
    global _COUNTER
    _COUNTER = counter


def tick(n: int = 1) -> None:
    """Count ``n`` units of work done (nothing when no counter is set)."""
    c = _COUNTER
    if c is not None:
        with c.get_lock():
            c.value += n


@contextlib.contextmanager
def counting() -> Iterator:
    """A shared counter for this process and the workers it starts while the block runs."""
    global _COUNTER
    ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context()
    c, old = ctx.Value("q", 0), _COUNTER
    _COUNTER = c
    try:
        yield c
    finally:
        _COUNTER = old


def watch(futures, bar, counter, offset: int = 0, poll: float = 0.5):
    """Yield each future of ``futures`` as it finishes, keeping ``bar`` at ``offset`` plus the
    counter's value meanwhile (the work done inside the unfinished ones shows too)."""
    from concurrent.futures import FIRST_COMPLETED, wait

    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=poll, return_when=FIRST_COMPLETED)
        if bar is not None and counter is not None:
            bar.n = offset + counter.value
            bar.refresh()
        yield from done


@contextlib.contextmanager
def bar_thread(bar, counter, period: float = 1.0, offset: int = 0):
    """Keep ``bar`` at ``offset`` plus the counter's value from a thread while the block runs (the
    block itself computes, in this process or in workers)."""
    import threading

    stop = threading.Event()

    def run():
        while not stop.wait(period):
            if bar is not None and not getattr(bar, "disable", False):
                bar.n = offset + counter.value
                bar.refresh()

    th = threading.Thread(target=run, name="progress", daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()
        if bar is not None and not getattr(bar, "disable", False):
            bar.n = offset + counter.value
            bar.refresh()


def digest(*parts) -> str:
    """SHA-256 of the JSON of ``parts`` (sorted keys): the key of a saved step."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


class Checkpoint:
    """Finished steps of long work, one JSON line each: ``{"key": ..., **step}``.

    Parameters
    ----------
    path : path-like or None
        The JSONL file (None: nothing is saved or read).
    """

    def __init__(self, path):
        self.path = None if path is None else pathlib.Path(path)
        self.steps: dict[str, dict] = {}
        self.ignored = 0
        if self.path is not None and self.path.is_file():
            for ln in self.path.read_text(errors="replace").splitlines():
                try:
                    rec = json.loads(ln)
                except json.JSONDecodeError:  # a line cut by a crash: that step is redone
                    continue
                if isinstance(rec, dict) and isinstance(rec.get("key"), str):
                    self.steps[rec["key"]] = rec

    def get(self, key: str):
        """The saved step of ``key``, or None."""
        return self.steps.get(key)

    def save(self, key: str, step: dict) -> None:
        """Append a finished step (one ``os.write``; a full disk is a one-line ``ValueError``)."""
        self.steps[key] = {"key": key, **step}
        if self.path is None:
            return
        from .._io import WriteFailed

        data = (json.dumps({"key": key, **step}, default=float) + "\n").encode()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            try:
                if os.write(fd, data) != len(data):
                    raise OSError(28, "a short write: the disk is full?")
            finally:
                os.close(fd)
        except OSError as exc:
            raise WriteFailed(f"{self.path}: cannot save a finished step ({exc.strerror or exc}); "
                              f"{len(self.steps) - 1} are saved there: make room, then run the same command "
                              "again to resume") from None

    def count(self, keys) -> int:
        """How many of ``keys`` are saved."""
        return sum(k in self.steps for k in keys)
