"""Derive the CSV tables of the bundled ``vega-c-like`` mission from public numbers.

Run from anywhere (with vegasim installed): ``python missions/vega-c-like/derive_tables.py``.
In order (each step needs the tables before it):

1. ``thrust.csv`` from the P120C thrust shape below, scaled to the public total impulse
   (:func:`vegasim.thrust.derive_thrust_table`);
2. ``aero.csv`` and ``aero_distribution.csv`` from ``outline.csv`` (slender-body theory,
   :func:`vegasim.mission.derive_aero_tables`) with the axial force below;
3. ``mass_properties.csv`` and ``bending.csv`` from the stack description (``stack.csv``,
   ``stack_items.csv``, ``mission.toml [structure]``: one mass model), then
   ``qalpha_envelope.csv`` from the structural allowables of the stack along the nominal ascent
   (:func:`vegasim.loads.derive_structural_tables`).

Every table is registered in ``derived.json`` with its inputs (:mod:`vegasim.derived`), so
``vega mission --mission vega-c-like`` refuses a table whose inputs changed. Then ``vega baseline --search --mission vega-c-like`` writes
the mission's ``baseline_rule.csv``.
"""
from __future__ import annotations

import pathlib

from vegasim.mission import derive_aero_tables, derive_thrust_table
from vegasim.structure import derive_structural_tables

HERE = pathlib.Path(__file__).resolve().parent
BY = "python missions/vega-c-like/derive_tables.py"

# --------------------------------------------------------------------------- thrust
# Shape of the P120C vacuum thrust relative to the start thrust (estimate; the public data are
# the maximum 4.5-4.65 MN, the 142 t of propellant, Isp 278.5 s and the 133-135 s burn, see
# mission.toml): ignition transient to the start thrust, a short plateau at the maximum (the
# grain designed for the high liftoff thrust of the Ariane 6 boosters), strongly regressive
# through max-Q (the mean vacuum thrust is only 2.9 MN), tail-off. Scaled to the impulse.
T_KNOTS = [0.0, 0.4, 3.0, 12.0, 25.0, 40.0, 55.0, 70.0, 85.0, 100.0, 115.0, 125.0, 130.0, 134.0, 135.0]
SHAPE = [0.0, 1.0, 1.03, 1.04, 0.95, 0.80, 0.66, 0.56, 0.49, 0.44, 0.39, 0.32, 0.18, 0.05, 0.0]

tc = derive_thrust_table(HERE, T_KNOTS, SHAPE, "P120C thrust-time curve (vacuum) and mass flow. Time from ignition "
                         "= liftoff.", by=BY)
print(f"thrust: scale {tc.scale:.4f}, Isp_eff {tc.isp_eff:.1f} s, max vacuum thrust {tc.thrust_vac.max() / 1e6:.3f} MN")

# --------------------------------------------------------------------------- aerodynamics
# CN_alpha, x_cp and the normal-force distribution from outline.csv (slender-body theory:
# aero.csv and aero_distribution.csv; the fairing, its boat-tail and both flares of the outline).
# The outline gives no axial force: CA versus Mach is vv05-like's, the power-off axial force of a
# slender solid launcher's Missile-DATCOM deck (Zipfel, CADAC ROCKET6G aero_deck_SLV.asc, Mach 0.05
# read as 0), a shape reference (estimate: Vega-C's slenderness 34.8/3.4 = 10.2 is VEGA's, 10.0).
AERO_MACH = [0.0, 0.6, 0.8, 0.95, 1.05, 1.2, 1.6, 2.0, 3.0, 4.5, 6.0]
AERO_CA = [0.230, 0.248, 0.493, 0.778, 0.971, 1.043, 0.677, 0.575, 0.497, 0.439, 0.398]
deck, dist = derive_aero_tables(HERE, AERO_MACH, AERO_CA,
                                "Missile-DATCOM deck of Zipfel's three-stage solid launcher (CADAC ROCKET6G "
                                "aero_deck_SLV.asc, power off), a shape reference for a slender solid launcher "
                                "(estimate for Vega-C); Mach 0.05 read as 0; set in derive_tables.py", by=BY)
print(f"aero: CN_alpha {dist.cn_alpha:.3f} /rad, x_cp {dist.x_cp:.3f} m")

# ------------------------------- mass properties, bending modes, Qalpha envelope (in this order)
# (what `vega mission --derive --mission vega-c-like` regenerates)
derive_structural_tables(HERE, by="vega mission --derive")
