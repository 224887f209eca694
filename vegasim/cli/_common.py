"""Argument helpers shared by the ``vega`` subcommands (one place for each check).

Errors are :class:`ValueError` with one line naming the option; :func:`vegasim.cli.main` prints
them without a traceback, exit status 2.
"""
from __future__ import annotations

import argparse
import math
import pathlib
import re

from .._io import RESULTS

__all__ = ["results_dir", "REFERENCE_MISSION", "add_common", "add_keep_stale", "load_mission", "parse_delta", "int_at_least", "positive_int", "nonnegative_int", "float_at_least", "nonnegative_float", "load_schedule", "spec_name", "check_wind"]


#: the bundled mission whose results sit directly in :data:`RESULTS` (any other mission's go
#: to ``vega-results/<mission>/``)
REFERENCE_MISSION = "vv05-like"


def results_dir(mission, *parts: str) -> pathlib.Path:
    """Default output folder of a command for a mission.

    Parameters
    ----------
    mission : Mission, str or path-like
        A :class:`~vegasim.mission.Mission`, a bundled name or a folder.
    *parts : str
        The folder's path under the mission's results.

    Returns
    -------
    pathlib.Path
        ``vega-results/<parts>`` for the reference mission (named ``vv05-like`` in its
        ``mission.toml``), ``vega-results/<mission name>/<parts>`` for any other, so that the
        results of two missions never overwrite each other; never the repository's bundled
        ``results/``.
    """
    import re

    name = mission.name if hasattr(mission, "tables") else None  # a Mission (a Path has a .name too)
    if name is None:
        from ..mission import mission_folder, read_mission_toml

        meta, _, _ = read_mission_toml(mission)
        name = str(meta.get("name", mission_folder(mission).name))
    if name == REFERENCE_MISSION:
        return RESULTS.joinpath(*parts)
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._") or "mission"
    return RESULTS.joinpath(safe, *parts)


def add_common(sp):
    """Add the options every subcommand takes (``--mission``).

    Parameters
    ----------
    sp : argparse.ArgumentParser
        A subcommand's parser.

    Returns
    -------
    argparse.ArgumentParser
        ``sp``.
    """
    sp.add_argument("--mission", default="vv05-like", help="bundled mission name or folder (default vv05-like)")
    return sp


def add_keep_stale(sp):
    """``--keep-stale-baseline``: the option of every command that uses the baseline rule."""
    sp.add_argument("--keep-stale-baseline", action="store_true",
                    help="use the mission's baseline rule even if it is stale (an input changed since "
                         "vega baseline --search derived it), e.g. while a new search runs; every result "
                         "written says so")
    return sp


def load_mission(args):
    """The mission of ``--mission``, with ``--keep-stale-baseline`` applied.

    With the option and a stale rule, one ``note:`` line on stderr says why the rule is stale,
    and every result the command writes records it (:func:`vegasim._io.add_note`: CSV header
    lines, JSON ``notes``, PNG metadata; the campaign records' provenance).
    """
    import sys

    import vegasim

    m = vegasim.load_mission(args.mission)
    if getattr(args, "keep_stale_baseline", False):
        from .._io import add_note
        from ..controller import keep_stale_baseline, stale_rule

        keep_stale_baseline(m)
        why = stale_rule(m)
        if why:
            note = f"stale baseline rule kept (--keep-stale-baseline): {why}"
            print(f"note: {note}", file=sys.stderr)
            add_note(note)
    return m


def parse_delta(items, actuation: bool = True, command: str = "") -> dict[str, float]:
    """``["rho=1", "dTc=-0.5"]`` -> ``{"rho": 1.0, "dTc": -0.5}``, checked (names, values in [-1, 1]).

    Parameters
    ----------
    items : list of str or None
        ``flag=value`` items and case files (``*.json``).
    actuation : bool
        Accept the actuation flags ``tau`` and ``TVC``.
    command : str
        The command, for the message rejecting actuation flags.

    Returns
    -------
    dict
        ``{flag: value}``.

    Raises
    ------
    ValueError
        A malformed item, a flag given twice, an unknown flag, a value outside [-1, 1], an
        unreadable case file, or an actuation flag with ``actuation=False``.

    Notes
    -----
    An item ending in ``.json`` is a case file, ``{"delta": {flag: value}}`` (as ``vega mu`` writes
    ``worst_case.json``); ``flag=value`` items override its flags. A flag given twice as
    ``flag=value`` is an error (the last one would silently win). With ``actuation=False`` the
    actuation flags (``tau``, ``TVC``), which the command's model does not contain, are rejected
    rather than ignored.
    """
    from ..plant import ACTUATION_FLAGS, check_delta

    from_files: dict[str, float] = {}
    out: dict[str, float] = {}
    for it in items or []:
        if "=" not in it and it.endswith(".json"):
            from_files.update(_delta_file(it))
            continue
        if "=" not in it:
            raise ValueError(f"--delta expects flag=value or a case .json file, got '{it}'")
        k, v = (x.strip() for x in it.split("=", 1))
        try:
            x = float(v)
        except ValueError:
            raise ValueError(f"--delta {k}: '{v}' is not a number") from None
        if k in out:
            raise ValueError(f"--delta {k} given twice ({out[k]:g} and {x:g}): give each flag once")
        out[k] = x
    out = {**from_files, **out}
    for k in out:
        if not actuation and k in ACTUATION_FLAGS:
            raise ValueError(f"--delta {k}: the actuation flags ({', '.join(ACTUATION_FLAGS)}) do not enter the "
                             f"launcher's linear model of '{command}' (eq. 16-18, no actuator or delay); "
                             "they act in vega simulate, campaign and the loop margins")
    check_delta(out)
    return out


def _delta_file(path: str) -> dict[str, float]:
    """Flags of a case file ``{"delta": {flag: value}}``; errors name the file."""
    import json

    p = pathlib.Path(path)
    if not p.is_file():
        raise ValueError(f"--delta: case file {p} not found")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    d = data.get("delta") if isinstance(data, dict) else None
    if not isinstance(d, dict):
        raise ValueError(f"{p}: expected an object {{\"delta\": {{flag: value}}}}")
    out = {}
    for k, v in d.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{p}: delta.{k} = {v!r} is not a number")
        out[str(k)] = float(v)
    return out


def int_at_least(minimum: int):
    """An argparse ``type``: a whole number ``>= minimum``, else the option's one-line error.

    Parameters
    ----------
    minimum : int
        The smallest value accepted.

    Returns
    -------
    callable
        ``parse(text) -> int``, raising ``argparse.ArgumentTypeError``.
    """
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got '{text}'") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {v}")
        return v

    parse.__name__ = f"int>={minimum}"
    return parse


#: argparse types of counts (``--runs``, ``--workers``, ``--starts``, ...) and of seeds, mode counts
positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)


def float_at_least(minimum: float, unit: str = ""):
    """An argparse ``type``: a finite number ``>= minimum``, else the option's one-line error.

    Parameters
    ----------
    minimum : float
        The smallest value accepted.
    unit : str, optional
        What the number counts, for the message (``"seconds"``: "a number of seconds >= 0").

    Returns
    -------
    callable
        ``parse(text) -> float``, raising ``argparse.ArgumentTypeError``.
    """
    what = f"a number of {unit} >= {minimum:g}" if unit else f"a number >= {minimum:g}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got '{text}'") from None
        if not (math.isfinite(v) and v >= minimum):
            raise argparse.ArgumentTypeError(f"must be a finite number{f' of {unit}' if unit else ''} "
                                             f">= {minimum:g}, got {text}")
        return v

    parse.__name__ = f"float>={minimum:g}"
    return parse


#: argparse type of a gain or a level >= 0 (``--load-gain``)
nonnegative_float = float_at_least(0.0)


def load_schedule(mission, name: str, flag: str = "--controller"):
    """The gain schedule of a ``--controller`` (or ``--compare``) option.

    A CSV's notes (e.g. the span of design times it covers,
    :func:`vegasim.controller.resolve_controller`) are printed as ``note:`` lines on stderr.

    Parameters
    ----------
    mission : Mission
        The mission.
    name : str
        ``baseline`` or the path of a gain-schedule CSV (missing filter columns from the baseline).
    flag : str, optional
        The option that named it, for the message (default ``"--controller"``).

    Returns
    -------
    vegasim.controller.GainSchedule

    Raises
    ------
    ValueError
        ``name`` is neither ``baseline`` nor an existing file, or the CSV is bad.
    """
    import sys

    from ..controller import resolve_controller

    if name != "baseline" and not pathlib.Path(name).is_file():
        raise ValueError(f"{flag}: '{name}' is neither 'baseline' nor an existing CSV file")
    sched = resolve_controller(mission, name)[0]
    for note in sched.meta.get("notes", ()):
        print(f"note: {flag} {name}: {note}", file=sys.stderr)
    return sched


def check_wind(mission, spec, flag: str = "--wind"):
    """Resolve a wind spec now (a bad one fails in one line before anything runs) and say, in a
    ``note:`` line on stderr, when a wind CSV ends below the nominal ascent's burnout altitude:
    above its last altitude its last speed is held (``WindProfile`` holds its end values; the
    bundled profiles end at 30 km, as docs/winds.md says).

    Returns the :class:`~vegasim.environment.Wind`.
    """
    import sys

    from ..environment.wind import make_wind

    w = make_wind(spec)
    prof = getattr(w, "profile", None)
    base = str(spec).rpartition("+")[0] or str(spec) if spec is not None else ""
    user_csv = base.lower().endswith(".csv") or base.lower().startswith("csv:")
    if user_csv and prof is not None and len(prof.altitude):  # the bundled profiles' tops are in winds.md
        from ..plant import nominal_trajectory

        h_end = float(nominal_trajectory(mission)["h"].iloc[-1])
        if float(prof.altitude[-1]) < h_end:
            print(f"note: {flag} {spec}: the profile ends at {prof.altitude[-1] / 1e3:g} km, below the burnout "
                  f"altitude {h_end / 1e3:.1f} km: above it its last speed, {prof.speed[-1]:g} m/s, is held",
                  file=sys.stderr)
    return w


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+=-]+", "-", text).strip("-") or "x"


def spec_name(x) -> str:
    """A folder-name part for a controller or wind spec.

    Parameters
    ----------
    x : object
        A controller or wind spec (a name, a CSV path, ``"<profile>+<level>"``, None).

    Returns
    -------
    str
        A CSV by its file stem, None as ``no-wind``, other characters than letters, digits and
        ``.+=-`` replaced by ``-``.
    """
    def name(x):
        if x is None:
            return "no-wind"
        s = str(x)
        base, plus, level = s.rpartition("+")
        if plus and base:
            return f"{name(base)}+{level}"
        if s.lower().startswith("csv:"):
            s = s[4:]
        return pathlib.Path(s).stem if s.lower().endswith(".csv") else s

    return _slug(name(x))

