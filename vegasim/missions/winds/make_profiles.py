"""Regenerate the bundled design wind profiles ``missions/winds/*.csv`` and their figure.

Run from anywhere: ``python missions/winds/make_profiles.py``. It deletes the CSVs of this
folder that are not named design profiles' (a renamed or removed profile leaves no stale file),
writes one ``NAME.csv`` per profile of :data:`vegasim.design_wind.DESIGN_PROFILES`
(``altitude_m,speed_mps``, provenance as ``#`` header lines), their properties to
``results/winds/design_profiles.csv`` (:func:`vegasim.design_wind.design_profiles_table`) and,
with matplotlib, their figure to ``results/winds/design_profiles.png``
(:func:`vegasim.wind.plot_wind_profiles`). Needs only the installed package.

With ``--sweep`` it first flies the bundled vv05-like baseline through each profile with every
gust wavelength of :data:`vegasim.environment.GUST_SWEEP` (:func:`vegasim.sim.gust_wavelength_sweep`)
and writes ``results/winds/gust_sweep.csv`` with the worst case per profile: the wavelength that
``DESIGN_PROFILE_SPECS`` then keeps (it prints a warning when a spec holds another one).

The profiles are a function of the parameters in ``vegasim/environment/wind/_design.py``
(``DESIGN_PROFILE_SPECS``); to build profiles for another mission call
:func:`vegasim.design_wind.design_profile` with that mission's envelope and altitudes and write
them with ``WindProfile.to_csv``.
"""
from __future__ import annotations

import pathlib
import sys

from vegasim.environment.wind import DESIGN_PROFILE_SPECS, DESIGN_PROFILES, design_profiles_table

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[2]  # the repository: vegasim/missions/winds/ -> ../../..


def sweep() -> None:
    import pandas as pd

    import vegasim
    from vegasim.sim import gust_wavelength_sweep

    mission = vegasim.load_mission("vv05-like")
    out = []
    for name, spec in DESIGN_PROFILE_SPECS.items():
        df = gust_wavelength_sweep(mission, spec).assign(profile=name)
        out.append(df)
        worst = df[df["worst"]].iloc[0]
        flag = "" if worst["wavelength_m"] == spec.gust_wavelength else (
            f"  <- DESIGN_PROFILE_SPECS holds {spec.gust_wavelength:g} m: update it")
        print(f"{name}: worst wavelength {worst['wavelength_m']:g} m, Qalpha peak "
              f"{worst['Qalpha_peak'] / (1e3 * 3.141592653589793 / 180):.1f} kPa deg at "
              f"{worst['h_at_Qalpha_peak'] / 1e3:.2f} km{flag}")
    path = ROOT / "results" / "winds" / "gust_sweep.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="utf-8") as f:
        f.write("# gust wavelength sweep: nominal vv05-like baseline flight per profile and wavelength, "
                "no turbulence, noise seed 0 (vegasim.sim.gust_wavelength_sweep; Qalpha_peak in Pa rad, h in m)\n")
        pd.concat(out).to_csv(f, index=False, float_format="%.6g")
    print(f"wrote {path.relative_to(ROOT)}")


def main() -> None:
    if "--sweep" in sys.argv[1:]:
        sweep()
    keep = {f"{name}.csv" for name in DESIGN_PROFILES}
    for old in sorted(HERE.glob("*.csv")):
        if old.name not in keep:
            old.unlink()
            print(f"removed {old.relative_to(ROOT)}")
    for name, prof in DESIGN_PROFILES.items():
        path = HERE / f"{name}.csv"
        prof.to_csv(path)
        print(f"wrote {path.relative_to(ROOT)}")
    table = design_profiles_table()
    out_dir = ROOT / "results" / "winds"
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "design_profiles.csv"
    with path.open("w", encoding="utf-8") as f:
        f.write("# properties of the design wind profiles (vegasim.environment.design_profiles_table)\n")
        table.to_csv(f, float_format="%.6g")
    print(f"wrote {path.relative_to(ROOT)}")
    try:
        from vegasim.plots import plot_wind_profiles
    except ImportError:  # pragma: no cover
        return
    out = out_dir / "design_profiles.png"
    ax = plot_wind_profiles()
    ax.figure.savefig(out, dpi=120)
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
