"""Print the mission-data figures of docs/results.md "Old versus new mission data" as one JSON line.

``python scripts/mission_data_summary.py [MISSION]`` (default vv05-like) with whatever vegasim is
importable (``PYTHONPATH=<checkout>`` picks a branch): ``a6 = Q S_ref CN_alpha l_cp / I_yy``
(eq. 17) and ``l_cp = x_cg - x_cp`` along ``vegasim.nominal_trajectory``, the ascent's events
(``vegasim.plant.ascent_events``), the band where Q is within 3 % of its peak, the peak vacuum
thrust, and the minimum of the mission's ``qalpha_envelope.csv`` with its Mach number.
"""
import numpy as np, math, sys, json
import vegasim
from vegasim.plant import nominal_trajectory, ascent_events
m = vegasim.load_mission(sys.argv[1] if len(sys.argv) > 1 else "vv05-like")
tr = nominal_trajectory(m)
t = tr.index.to_numpy()
a6 = tr["Q"] * m.s_ref * tr["CN_alpha"] * (tr["x_cg"] - tr["x_cp"]) / tr["I_yy"]
ev = ascent_events(tr)
q = tr["Q"].to_numpy(); band = t[q >= 0.97 * q.max()]
env = m.tables["qalpha_envelope"]
i = int(np.argmin(env["qalpha_max"]))
out = {"a6_50": float(np.interp(50, t, a6)), "a6_max": float(a6.max()), "t_a6_max": float(t[int(a6.values.argmax())]),
       "l_cp_50": float(np.interp(50, t, tr["x_cg"] - tr["x_cp"])), "x_cp_50": float(np.interp(50, t, tr["x_cp"])),
       "t_mach1": ev["t_mach1"], "t_maxq": ev["t_maxq"], "max_q": ev["max_q"], "h_maxq": ev["h_maxq"],
       "plateau": [float(band.min()), float(band.max())], "peak_thrust": float(m.tables["thrust"]["thrust_vac"].max()),
       "h_burnout": ev["h_burnout"], "env_min_kpadeg": float(env["qalpha_max"][i] / (1e3*math.pi/180)), "env_min_mach": float(env["mach"][i]),
       "env_maxq_kpadeg": float(m.qalpha_max(ev["mach_maxq"]) / (1e3*math.pi/180))}
print(json.dumps(out))
