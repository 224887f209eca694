"""Derive the CSV tables of the bundled ``vv05-like`` mission from public numbers.

Run from anywhere (with vegasim installed): ``python missions/vv05-like/derive_tables.py``.
It rewrites ``thrust.csv`` (from the thrust-shape knots below), then
``mass_properties.csv`` and ``bending.csv`` from the stack description
(``stack.csv``, ``stack_items.csv``, ``mission.toml [structure]``) with
:func:`vegasim.stack.derive_mass_properties_table` and
:func:`vegasim.bending.derive_bending_table`. The numbers it starts from are in
``mission.toml`` (each with its source), in the stack files or below with their
source; everything derived is marked "derived" in the CSV headers, and every table it
writes is registered in ``derived.json`` with the inputs it came from
(:mod:`vegasim.derived`: ``vega mission`` refuses a table whose inputs changed). Last,
``qalpha_envelope.csv`` from the structural allowables of the stack along the nominal
ascent (:func:`vegasim.loads.derive_qalpha_envelope_table`); the three stack tables by
:func:`vegasim.loads.derive_structural_tables`, what ``vega mission --derive`` runs.
``aero.csv`` and ``aero_distribution.csv`` come from ``outline.csv``
(:func:`vegasim.mission.derive_aero_tables`, slender-body theory) with the axial force below.

This is the "derived: how" of the mission data: a user describing another launcher
edits mission.toml and the constants below, or writes the CSVs by any other means.
"""
from __future__ import annotations

import pathlib

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

HERE = pathlib.Path(__file__).resolve().parent
MISSION = tomllib.loads((HERE / "mission.toml").read_text())


def val(section: str, key: str) -> float:
    return float(MISSION[section][key]["value"])


# --------------------------------------------------------------------------- thrust
# Shape of the P80 vacuum thrust (estimate): fast ignition transient to the start thrust, peak
# at 15 s, a thrust bucket through the transonic climb (lowest at 40 s), a second hump at 62 s,
# tail-off at the end. Knots relative to the start thrust (the public sea-level start thrust
# converted to vacuum); the thrust after the transient is scaled so that the integral equals the
# public total impulse exactly, and the mass flow burns exactly the public propellant mass
# (vegasim.mission.derive_thrust_table). The knots at 15-92 s and mission.toml's pitch-over angle
# were fitted (Nelder-Mead, with a penalty on the shape's curvature) to the public VV01 timeline:
# Mach 1 at 30.7 s, max Q at 53 s above 12.2 km, peak vacuum thrust 3.0 MN (2.98-3.04 MN public),
# P80 separation near 60 km; what the fit reaches is in docs/results.md ("Nominal ascent"). The
# real curve is not public: the bucket is what these four numbers ask of the shape.
from vegasim.mission import derive_thrust_table  # noqa: E402

BY = "python missions/vv05-like/derive_tables.py"
burn_time = val("propulsion", "burn_time")
t_knots = [0.0, 0.4, 3.0, 15.0, 25.0, 40.0, 50.0, 62.0, 75.0, 92.0, 100.0, 104.0, 107.0, burn_time - 1.0, burn_time]
shape = [0.0, 1.0, 1.07, 1.2185, 1.0246, 0.7277, 1.0279, 1.1764, 0.951, 0.56, 0.56, 0.46, 0.27, 0.08, 0.0]
tc = derive_thrust_table(HERE, t_knots, shape, "P80 thrust-time curve (vacuum) and mass flow. Time from ignition "
                         "= liftoff.", by=BY)
s, isp_eff = tc.scale, tc.isp_eff

print(f"thrust scale {s:.4f}, Isp_eff {isp_eff:.1f} s")

# --------------------------------------------------------------------------- aerodynamics
# CN_alpha, x_cp and the normal-force distribution from outline.csv (slender-body theory,
# vegasim.mission.derive_aero_tables: aero.csv and aero_distribution.csv). The outline gives no
# axial force: CA versus Mach is the power-off axial force of a slender solid launcher's
# Missile-DATCOM deck (Zipfel, CADAC ROCKET6G aero_deck_SLV.asc, Mach 0.05 read as 0), a shape
# reference for VEGA (estimate), the same numbers as the former hand-written aero.csv.
from vegasim.mission import derive_aero_tables  # noqa: E402

AERO_MACH = [0.0, 0.6, 0.8, 0.95, 1.05, 1.2, 1.6, 2.0, 3.0, 4.5, 6.0]
AERO_CA = [0.230, 0.248, 0.493, 0.778, 0.971, 1.043, 0.677, 0.575, 0.497, 0.439, 0.398]
deck, dist = derive_aero_tables(HERE, AERO_MACH, AERO_CA,
                                "Missile-DATCOM deck of Zipfel's three-stage solid launcher (CADAC ROCKET6G "
                                "aero_deck_SLV.asc, power off), a shape reference for a slender solid launcher "
                                "(estimate for VEGA); Mach 0.05 read as 0; set in derive_tables.py", by=BY)
print(f"aero: CN_alpha {dist.cn_alpha:.3f} /rad, x_cp {dist.x_cp:.3f} m")

# ------------------------------------------------- mass properties, bending modes, Qalpha envelope
# One mass model (vegasim.stack: stack.csv, stack_items.csv, mission.toml [structure])
# gives the mass properties and the finite-element beam of the bending modes
# (vegasim.bending); then the Qalpha envelope from the structural allowables of stack.csv
# along the nominal ascent (vegasim.loads), which needs both. Each table is registered in
# derived.json with its inputs.
from vegasim.structure import derive_structural_tables  # noqa: E402

# `vega mission --derive` regenerates these three (any mission with a stack description)
derive_structural_tables(HERE, by="vega mission --derive")
