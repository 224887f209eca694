"""Small file helpers shared by the commands: output folders checked before any computation,
atomic writes (temporary file in the same folder, then ``os.replace``), so a failed or
interrupted write never leaves a half-written result nor destroys the previous one, the
one-writer lock of an output folder, and digests of what a file says rather than of its bytes
(:func:`content_digest` for data files, :func:`source_digest` for code), which records and
resumable work are keyed on.

Errors are :class:`ValueError` with one line naming the argument or the file (the ``vega``
command prints them without a traceback). Written files get the permissions of an ordinary
``open()`` under the user's umask (``0o666 & ~umask``), not the private 0600 of a temporary file.
"""
from __future__ import annotations

import ast
import contextlib
import hashlib
import json
import os
import pathlib
import sys
import tempfile
import threading
from typing import Any, Iterable, Iterator

import pandas as pd

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

__all__ = ["check_out_dir", "atomic_path", "write_text", "write_json", "write_csv", "save_figure",
           "RESULTS", "BUNDLED_RESULTS", "portable_path", "folder_lock", "FolderBusy", "Interrupted",
           "WriteFailed", "WorkStopped", "file_mode", "LOCK_FILE", "add_note", "clear_notes", "notes",
           "content_digest", "source_digest"]

#: the default output folder of the commands, relative to the current folder: a user's own folder,
#: never the repository's bundled ``results/`` (which only the reproduction command, or an explicit
#: ``--out results/...``, writes)
RESULTS = pathlib.Path("vega-results")
#: the repository's bundled results (git-tracked; read by the tests and the docs)
BUNDLED_RESULTS = pathlib.Path("results")


class FolderBusy(ValueError):
    """Another process holds the one-writer lock of an output folder (:func:`folder_lock`)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during long work, re-raised with one line saying what is saved and how to resume
    (``vega`` prints it and exits with status 130)."""


class WriteFailed(ValueError):
    """A result could not be written during long work (a full disk): one line saying what is
    saved and how to resume (``vega`` exits with status 2)."""


class WorkStopped(RuntimeError):
    """Long work stopped by a failure that is not the user's input (a worker process that died):
    one line saying what is saved and how to resume (``vega`` exits with status 1)."""


_NOTES: list[str] = []  # what every result written by this command must say (set by the command line)


def add_note(text: str) -> None:
    """Have every result file written from now on say ``text`` (e.g. that a stale baseline rule
    was kept): in the header line of a CSV (:func:`write_csv`), as ``"notes"`` in a JSON object
    (:func:`write_json`), in a PNG's metadata (:func:`save_figure`). The ``vega`` command line
    sets the notes of one command and clears them (:func:`clear_notes`).

    Parameters
    ----------
    text : str
        One line.
    """
    text = " ".join(str(text).split())
    if text and text not in _NOTES:
        _NOTES.append(text)


def clear_notes() -> None:
    """Forget the notes of :func:`add_note`."""
    _NOTES.clear()


def notes() -> tuple[str, ...]:
    """The notes every result now carries (:func:`add_note`).

    Returns
    -------
    tuple of str
        The notes, in the order they were added.
    """
    return tuple(_NOTES)


_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux
    ``/proc/self/status``), else by the set-and-restore of ``os.umask`` under a lock."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        old = os.umask(0o022)
        os.umask(old)
    return old


def file_mode() -> int:
    """Permission bits of a new file under the user's umask (``0o666 & ~umask``), what ``open()``
    gives; ``tempfile.mkstemp`` always gives 0600.

    Returns
    -------
    int
        The mode bits.
    """
    return 0o666 & ~_umask()


_HELD: dict[str, list] = {}  # realpath of a locked folder -> [fd, depth] (this process)
_HELD_LOCK = threading.Lock()
#: the lock file of an output folder (hidden; left in place: removing it would race another writer)
LOCK_FILE = ".vega-lock"


def _try_lock(fd: int) -> bool:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False
    try:
        # a POSIX record lock: held by this process only (forked workers do not inherit it) and
        # released by the kernel when the process ends, however it ends (kill -9 included)
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


@contextlib.contextmanager
def folder_lock(folder, what: str = "output folder", flag: str = "--out") -> Iterator[pathlib.Path]:
    """Hold the one-writer lock of ``folder`` while the body runs.

    The lock is an OS lock on the hidden file :data:`LOCK_FILE` in the folder, taken before the
    body writes anything and released by the kernel when the process ends, even by ``kill -9``.
    The holder writes its pid and command line into the file, so that a second writer's message
    can name it. Re-entrant within one process (a campaign's batch inside the campaign).

    Parameters
    ----------
    folder : str or path-like
        The output folder (created if needed).
    what : str, optional
        What the folder holds, for the message (e.g. ``"campaign folder"``).
    flag : str, optional
        The option that named the folder, for the message (default ``"--out"``).

    Yields
    ------
    pathlib.Path
        The folder.

    Raises
    ------
    FolderBusy
        One line naming the folder and the process that holds it.
    ValueError
        If the folder or its lock file cannot be made.
    """
    p = check_out_dir(folder, flag=flag)  # made and writable, or the one-line error of an output folder
    key = os.path.realpath(p)
    with _HELD_LOCK:
        held = _HELD.get(key)
        if held is not None:
            held[1] += 1
    if held is not None:
        try:
            yield p
        finally:
            with _HELD_LOCK:
                held[1] -= 1
        return
    lf = p / LOCK_FILE
    try:
        fd = os.open(lf, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise ValueError(f"{lf}: cannot make the folder's lock file ({exc.strerror or type(exc).__name__})") from None
    if not _try_lock(fd):
        try:
            holder = os.read(fd, 4096).decode("utf-8", "replace").strip()
        except OSError:
            holder = ""
        os.close(fd)
        who = f" ({holder.splitlines()[0][:200]})" if holder else ""
        raise FolderBusy(f"{p}: another process is writing this {what}{who}; wait for it to end, or give "
                         f"another {flag} folder")
    try:
        with contextlib.suppress(OSError):  # who holds it: for the message of a second writer only
            os.ftruncate(fd, 0)
            prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "python"
            prog = "vega" if prog in ("vega", "__main__.py") else prog
            os.pwrite(fd, f"pid {os.getpid()}: {' '.join([prog, *sys.argv[1:]])[:300]}\n".encode(), 0)
        with _HELD_LOCK:
            _HELD[key] = [fd, 1]
        yield p
    finally:
        with _HELD_LOCK:
            _HELD.pop(key, None)
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # releases the lock


def check_out_dir(path, flag: str = "--out", files: Iterable[str] = ()) -> pathlib.Path:
    """Make ``path`` a writable folder now, before the computation whose results go there.

    Creates the folder (and its parents) if needed and probes it with a temporary file (removed
    at once). ``files`` are the names that will be written: none may be an existing folder.

    Parameters
    ----------
    path : str or path-like
        The output folder.
    flag : str, optional
        The command-line option that named it, for the message (default ``"--out"``).
    files : iterable of str, optional
        File names that will be written into it.

    Returns
    -------
    pathlib.Path
        The folder, created and writable.

    Raises
    ------
    ValueError
        ``"<flag> <path>: <problem>"``: a parent or the path itself is a regular file, the
        folder cannot be created or is not writable, or a result name is taken by a folder.
    """
    p = pathlib.Path(path)
    for anc in (p, *p.parents):
        if anc.exists() or anc.is_symlink():
            if not anc.is_dir():
                where = "is a file" if anc == p else f"goes through the file {anc}"
                raise ValueError(f"{flag} {path}: {where}, not a folder")
            break
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p, prefix=".vega-probe-"):
            pass
    except OSError as exc:
        raise ValueError(f"{flag} {path}: cannot write there ({exc.strerror or type(exc).__name__})") from None
    for name in files:
        if (p / name).is_dir():
            raise ValueError(f"{flag} {path}: '{name}' is a folder, cannot write the result file there")
    return p


@contextlib.contextmanager
def atomic_path(path) -> Iterator[pathlib.Path]:
    """Yield a temporary path next to ``path`` (same suffix); on success it replaces ``path``.

    The temporary file is removed if the body raises. An ``OSError`` (folder gone, disk full,
    ``path`` taken by a folder) becomes a one-line ``ValueError`` naming ``path``. The parent
    folder is created if needed.

    Parameters
    ----------
    path : str or path-like
        The file to write.

    Returns
    -------
    contextlib.AbstractContextManager
        A context manager (``with atomic_path(p) as tmp: ...``) whose value is the temporary
        path.

    Yields
    ------
    pathlib.Path
        The temporary path to write; it replaces ``path`` when the ``with`` body ends without
        an exception.

    Raises
    ------
    ValueError
        ``"<path>: cannot write (<reason>)"`` on an ``OSError``.
    """
    path = pathlib.Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
        try:
            os.fchmod(fd, file_mode())  # mkstemp's 0600 would make every result private
        except (AttributeError, OSError):  # pragma: no cover - no fchmod (Windows)
            pass
        os.close(fd)
    except OSError as exc:
        raise ValueError(f"{path}: cannot write ({exc.strerror or type(exc).__name__})") from None
    tmp = pathlib.Path(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise ValueError(f"{path}: cannot write ({exc.strerror or type(exc).__name__})") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically.

    Parameters
    ----------
    path : str or path-like
        The file.
    text : str
        Its content.

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        If the file cannot be written (:func:`atomic_path`).
    """
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return pathlib.Path(path)


def write_json(path, obj, indent: int = 2) -> pathlib.Path:
    """Write ``obj`` as JSON (and a final newline) atomically.

    Parameters
    ----------
    path : str or path-like
        The file.
    obj : object
        A JSON-serialisable object.
    indent : int, optional
        Indentation (default 2).

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        If the file cannot be written.
    TypeError
        If ``obj`` is not JSON-serialisable.
    """
    if _NOTES and isinstance(obj, dict):
        obj = {**obj, "notes": list(_NOTES)}
    return write_text(path, json.dumps(obj, indent=indent) + "\n")


def write_csv(path, df: pd.DataFrame, comment: str, index: bool = False, float_format: str = "%.8g") -> pathlib.Path:
    """Write ``df`` as CSV under a one-line ``# comment`` header (units, inputs), atomically;
    creates the folder.

    Parameters
    ----------
    path : str or path-like
        The file.
    df : pandas.DataFrame
        The table, in the units the comment states (SI for the library's tables).
    comment : str
        The header text (its whitespace collapsed to one line).
    index : bool, optional
        Write the index (default False).
    float_format : str, optional
        ``printf`` format of the numbers (default ``"%.8g"``).

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        If the file cannot be written.
    """
    path = pathlib.Path(path)
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write("# " + " ".join((comment + "".join(f"; NOTE: {n}" for n in _NOTES)).split()) + "\n")
        df.to_csv(fh, index=index, float_format=float_format)
    return path


def save_figure(fig, path, **kwargs) -> pathlib.Path:
    """``fig.savefig(path, **kwargs)`` atomically (the format follows the suffix of ``path``).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or path-like
        The file; its suffix gives the format unless ``format`` is passed.
    **kwargs : dict
        Keyword arguments passed to ``fig.savefig``.

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        If the file cannot be written.
    """
    path = pathlib.Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or None)
    if _NOTES and kwargs["format"] == "png":
        kwargs["metadata"] = {**kwargs.get("metadata", {}), "Comment": "; ".join(_NOTES)}
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return path


def portable_path(path) -> str:
    """``path`` relative to the current folder if it lies inside it, else its last two parts.

    What a record may say about where an input came from (e.g. ``missions/vv05-like``): never a
    machine's absolute path.

    Parameters
    ----------
    path : str or path-like
        The path.

    Returns
    -------
    str
        A POSIX path: relative to the current folder (``"."`` for the folder itself), else the
        last two components of the absolute path.
    """
    p = pathlib.Path(os.path.abspath(os.fspath(path)))
    try:
        return p.relative_to(pathlib.Path.cwd()).as_posix() or "."
    except ValueError:
        return pathlib.PurePosixPath(*p.parts[-2:]).as_posix() if len(p.parts) > 1 else p.name


# ---------------------------------------------------------------- digests of what a file says

def _sha256_text(kind: str, text: str) -> str:
    return hashlib.sha256(f"{kind}:".encode() + text.encode()).hexdigest()


def _drop_sources(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _drop_sources(v) for k, v in doc.items() if k != "source"}
    if isinstance(doc, list):
        return [_drop_sources(v) for v in doc]
    return doc


def content_digest(path) -> str:
    """SHA-256 of what a data file says, not of how it is written.

    A ``.csv`` file by its data lines (``#`` comment lines, which hold units and sources, and
    blank lines left out; each line stripped), a ``.toml`` file by its parsed values without
    the ``source`` fields, a ``.json`` file by its parsed value; any other file, or one that does
    not parse, by its bytes. So a comment or a source note edited keeps the digest, a number
    edited changes it.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    str
        The hex digest.
    """
    p = pathlib.Path(path)
    data = p.read_bytes()
    kind = p.suffix.lower()
    try:
        if kind == ".csv":
            lines = (ln.strip() for ln in data.decode("utf-8").splitlines())
            return _sha256_text("csv", "\n".join(ln for ln in lines if ln and not ln.startswith("#")))
        if kind == ".toml":
            return _sha256_text("toml", json.dumps(_drop_sources(tomllib.loads(data.decode("utf-8"))),
                                                   sort_keys=True, default=str))
        if kind == ".json":
            return _sha256_text("json", json.dumps(json.loads(data.decode("utf-8")), sort_keys=True))
    except (UnicodeDecodeError, ValueError, tomllib.TOMLDecodeError):  # not what its suffix says: its bytes
        pass
    return hashlib.sha256(data).hexdigest()


class _StripDocstrings(ast.NodeTransformer):
    """Remove the docstring of a module, class or function (its first statement, a string)."""

    def _strip(self, node):
        self.generic_visit(node)
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
        return node

    visit_Module = visit_ClassDef = visit_FunctionDef = visit_AsyncFunctionDef = _strip


def source_digest(path) -> str:
    """SHA-256 of a Python module's code without its docstrings and comments.

    The module is parsed, its docstrings removed and the tree written back as code
    (``ast.unparse``): comments, docstrings, blank lines and the layout of the code do not
    enter the digest; any change to what the code does changes it.

    Parameters
    ----------
    path : str or path-like
        The ``.py`` file.

    Returns
    -------
    str
        The hex digest (of the file's bytes if it does not parse).
    """
    text = pathlib.Path(path).read_bytes()
    # parsing and unparsing costs about 30 ms a module (0.5 s for a campaign's flight code): the
    # result is kept per content (the bytes' SHA-256 and the Python version, whose ast.unparse
    # writes the code), in this process and in $VEGASIM_CACHE (or ~/.cache/vegasim)/source-digests
    key = f"{hashlib.sha256(text).hexdigest()}-py{sys.version_info[0]}.{sys.version_info[1]}"
    hit = _SOURCE_DIGESTS.get(key)
    if hit is None:
        hit = _source_digest_cached(key)
    if hit is None:
        try:
            tree = _StripDocstrings().visit(ast.parse(text))
            hit = hashlib.sha256(ast.unparse(tree).encode()).hexdigest()
        except (SyntaxError, ValueError):
            hit = hashlib.sha256(text).hexdigest()
        _source_digest_store(key, hit)
    _SOURCE_DIGESTS[key] = hit
    return hit


_SOURCE_DIGESTS: dict[str, str] = {}


def _source_digest_dir() -> pathlib.Path:
    env = os.environ.get("VEGASIM_CACHE")
    return (pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "vegasim") / "source-digests"


def _source_digest_cached(key: str) -> str | None:
    """A stored digest (64 hex digits) or None; anything else in the file is ignored."""
    try:
        v = (_source_digest_dir() / key).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    return v if len(v) == 64 and all(c in "0123456789abcdef" for c in v) else None


def _source_digest_store(key: str, digest: str) -> None:
    """Store atomically (a temporary file renamed); an unusable cache folder is skipped."""
    d = _source_digest_dir()
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-")
        with os.fdopen(fd, "w") as fh:
            fh.write(digest)
        os.replace(tmp, d / key)
    except OSError:
        with contextlib.suppress(OSError, UnboundLocalError):
            os.unlink(tmp)


