"""Derive the CSV tables of the bundled ``vv05-like`` mission from public numbers.

Run from anywhere: ``python missions/vv05-like/derive_tables.py``. It rewrites
``thrust.csv``, ``mass_properties.csv`` and ``bending.csv`` in this folder. The
numbers it starts from are in ``mission.toml`` (each with its source) or below with
their source; everything this script computes is marked "derived" in the CSV
headers. ``aero.csv`` and ``qalpha_envelope.csv`` are written by hand (see their
headers). Needs numpy only.

This is the "derived: how" of the mission data: a user describing another launcher
edits mission.toml and the constants below, or writes the CSVs by any other means.
"""
from __future__ import annotations

import pathlib

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

HERE = pathlib.Path(__file__).resolve().parent
MISSION = tomllib.loads((HERE / "mission.toml").read_text())


def val(section: str, key: str) -> float:
    return float(MISSION[section][key]["value"])


def write_csv(name: str, header: list[str], columns: dict[str, np.ndarray], fmt: str = "%.6g") -> None:
    lines = [f"# {h}" for h in header]
    lines.append(",".join(columns))
    data = np.column_stack(list(columns.values()))
    for row in data:
        lines.append(",".join(fmt % v for v in row))
    (HERE / name).write_text("\n".join(lines) + "\n")


# --------------------------------------------------------------------------- thrust
# Shape of the P80 vacuum thrust (estimate): fast ignition transient to the start
# thrust, peak around 15 s, regressive through max-Q, tail-off at the end. Knots in
# MN (vacuum). The middle knots are then scaled so that the integral equals the
# public total impulse exactly.
burn_time = val("propulsion", "burn_time")
total_impulse = val("propulsion", "total_impulse_vac")
A_exit = np.pi * val("propulsion", "nozzle_exit_diameter") ** 2 / 4
p0 = 101325.0
T_start_sl = val("propulsion", "thrust_start_sl")

t_knots = np.array([0.0, 0.4, 3.0, 15.0, 30.0, 42.0, 55.0, 75.0, 92.0, 100.0, 104.0, 107.0, burn_time - 1.0, burn_time])
shape = np.array([0.0, 1.0, 1.07, 1.12, 0.98, 0.86, 0.96, 0.86, 0.74, 0.66, 0.50, 0.28, 0.08, 0.0])
# start knot is the public start thrust (sea level) converted to vacuum
T_start_vac = T_start_sl + p0 * A_exit
t = np.round(np.concatenate([np.arange(0.0, burn_time, 0.5), [burn_time]]), 3)
base = np.interp(t, t_knots, shape) * T_start_vac
# the ignition transient (t < 3 s) keeps the public start thrust; the scale on the
# rest ramps in between 3 and 15 s and is solved (linear) for the public impulse
w = np.clip((t - 3.0) / 12.0, 0.0, 1.0)
i0 = np.trapezoid(base, t)
i1 = np.trapezoid(base * w, t)
s = 1.0 + (total_impulse - i0) / i1
T_vac = base * (1.0 + (s - 1.0) * w)
# mass flow: propellant consumption follows the vacuum thrust with the effective Isp
# that burns exactly the public propellant mass with the public total impulse
m_prop = val("mass", "p80_propellant")
isp_eff = total_impulse / (m_prop * 9.80665)
mdot = T_vac / (isp_eff * 9.80665)
write_csv(
    "thrust.csv",
    [
        "P80 thrust-time curve (vacuum) and mass flow. Time from ignition = liftoff.",
        "t [s]: derived: 0.5 s grid over the public burn time (mission.toml propulsion.burn_time)",
        f"thrust_vac [N]: derived: estimated shape (derive_tables.py knots), start = public sea-level start thrust + p0*A_exit, scaled by {s:.4f} (ramped in from 3 to 15 s) so the integral is the public total impulse {total_impulse:.4g} N s",
        f"mdot [kg/s]: derived: thrust_vac/(Isp_eff g0), Isp_eff = I_tot/(m_prop g0) = {isp_eff:.2f} s burns exactly the public propellant mass",
        "Sea-level thrust is thrust_vac - p_a(h) A_exit (A_exit from the public exit diameter); the simulator applies it.",
    ],
    {"t": t, "thrust_vac": T_vac, "mdot": mdot},
)

# ------------------------------------------------------------------ mass properties
# Stage mass model (estimate): lumped items at stations measured from the nose (x aft
# positive), plus the P80 grain as a hollow cylinder burning from its bore outward.
L_tot = val("geometry", "length")
x_p80_fwd = L_tot - val("geometry", "p80_length")
items = [  # (mass kg, x_cg m, own I about its cg kg m^2, label)
    (val("mass", "fairing"), 3.6, val("mass", "fairing") * 7.18**2 / 12, "fairing"),
    (val("mass", "payload_avum"), 5.5, 0.0, "payload+AVUM"),
    (val("mass", "z9"), 9.5, val("mass", "z9") * 3.9**2 / 12, "Z9"),
    (val("mass", "z23"), 14.6, val("mass", "z23") * 7.5**2 / 12, "Z23+interstage"),
    (val("mass", "p80_inert") - val("nozzle", "m_n"), x_p80_fwd + 5.3, (val("mass", "p80_inert") - val("nozzle", "m_n")) * 11.0**2 / 12, "P80 case"),
    (val("nozzle", "m_n"), val("geometry", "x_pvp") + 0.6, val("nozzle", "I_o"), "nozzle"),
]
m_fixed = sum(i[0] for i in items)
grain_len = val("geometry", "p80_length") - 1.2
x_grain = x_p80_fwd + 0.6 + grain_len / 2
rho_grain = 1780.0  # kg/m^3, HTPB-class composite propellant (estimate)
R_o = val("geometry", "diameter") / 2 - 0.05
tt = np.arange(0.0, burn_time + 1e-9, 1.0)
if tt[-1] != burn_time:
    tt = np.append(tt, burn_time)
burnt = np.interp(tt, t, np.concatenate([[0.0], np.cumsum(0.5 * (mdot[1:] + mdot[:-1]) * np.diff(t))]))
m_grain = m_prop - burnt
R_i = np.sqrt(np.maximum(R_o**2 - m_grain / (rho_grain * np.pi * grain_len), 0.0))
m = m_fixed + m_grain
x_cg = (sum(i[0] * i[1] for i in items) + m_grain * x_grain) / m
I_yy = sum(i[2] + i[0] * (i[1] - x_cg) ** 2 for i in items)
I_yy = I_yy + m_grain * ((R_o**2 + R_i**2) / 4 + grain_len**2 / 12) + m_grain * (x_grain - x_cg) ** 2
write_csv(
    "mass_properties.csv",
    [
        "Vehicle mass properties versus time (P80 phase). x_cg from the nose, aft positive.",
        "t [s]: derived: 1 s grid",
        "m [kg]: derived: sum of the stage masses of mission.toml [mass] minus the propellant burnt (integral of thrust.csv mdot)",
        "x_cg [m]: derived: lumped stage mass model in derive_tables.py (stations are estimates), grain centroid fixed (radial burn)",
        "I_yy [kg m^2]: derived: same model, items as slender rods about their cg plus parallel axis; grain a hollow cylinder with density 1780 kg/m^3 (estimate) burning from the bore",
    ],
    {"t": tt, "m": m, "x_cg": x_cg, "I_yy": I_yy},
)

# ----------------------------------------------------------------------- bending
# Two free-free Euler-Bernoulli beam modes (uniform beam: shape estimate), mass
# normalised with the instantaneous total mass (unit generalised mass), evaluated at
# the PVP and the INS. Frequencies rise with time as the propellant burns (the shape
# of the public Greensite LPV data set); damping 0.005 (same source).
bl = np.array([4.730040745, 7.853204624])  # free-free roots of cos(bl)cosh(bl) = 1


def phi(xi, k):
    """Free-free uniform beam mode k at xi = x/L (x from the nose), mean square 1."""
    b = bl[k]
    s = (np.cosh(b) - np.cos(b)) / (np.sinh(b) - np.sin(b))
    x = b * xi
    return np.cosh(x) + np.cos(x) - s * (np.sinh(x) + np.sin(x))


def dphi(xi, k):
    b = bl[k]
    s = (np.cosh(b) - np.cos(b)) / (np.sinh(b) - np.sin(b))
    x = b * xi
    return b * (np.sinh(x) - np.sin(x) - s * (np.cosh(x) + np.cos(x)))  # d/dxi


xi_pvp = val("geometry", "x_pvp") / L_tot
xi_ins = val("ins", "x_ins") / L_tot
cols = {"t": tt}
f1 = np.interp(tt, [0, 20, 40, 60, 70, 90, 110], [16.5, 17.2, 17.8, 18.5, 18.8, 21.9, 25.2])
for k, w in enumerate([f1, 2.6 * f1]):
    scale = 1.0 / np.sqrt(m)  # unit generalised mass for a uniform beam of mass m
    # x in the model is positive towards the nose: d/dx_model = -(1/L) d/dxi
    cols[f"omega_{k + 1}"] = w
    cols[f"zeta_{k + 1}"] = np.full_like(tt, 0.005)
    cols[f"psi_pvp_{k + 1}"] = phi(xi_pvp, k) * scale
    cols[f"dpsi_pvp_{k + 1}"] = -dphi(xi_pvp, k) / L_tot * scale
    cols[f"psi_ins_{k + 1}"] = phi(xi_ins, k) * scale
    cols[f"dpsi_ins_{k + 1}"] = -dphi(xi_ins, k) / L_tot * scale
write_csv(
    "bending.csv",
    [
        "Bending modes versus time: natural frequency, damping, modal translation psi and rotation dpsi at the PVP and the INS.",
        "Modes are mass-normalised (unit generalised mass): q_i is in kg^0.5 m, psi in kg^-0.5, dpsi in kg^-0.5/m. Slopes are d/dx with x positive towards the nose.",
        "t [s]: derived: 1 s grid",
        "omega_1 [rad/s]: estimate: shape and level of the public Greensite LPV data set (AlessandroZavoli/Rocket-Attitude-Dynamics), rising with time",
        "omega_2 [rad/s]: estimate: 2.6 x omega_1 (free-free beam ratio 2.76, rounded down)",
        "zeta_* [-]: public LPV data set (damping 0.005)",
        "psi_pvp_*, psi_ins_* [kg^-0.5]: derived: uniform free-free Euler-Bernoulli modes at x_pvp/L and x_ins/L, scaled by 1/sqrt(m(t)) (estimate of the shapes)",
        "dpsi_pvp_*, dpsi_ins_* [kg^-0.5/m]: derived: uniform free-free Euler-Bernoulli modes at x_pvp/L and x_ins/L, scaled by 1/sqrt(m(t)) (estimate of the shapes)",
    ],
    cols,
    fmt="%.8g",
)
print(f"thrust scale {s:.4f}, Isp_eff {isp_eff:.1f} s, m0 {m[0]:.0f} kg, m_bo {m[-1]:.0f} kg, "
      f"x_cg {x_cg[0]:.2f}->{x_cg[-1]:.2f} m, I_yy {I_yy[0]:.3g}->{I_yy[-1]:.3g} kg m^2")
