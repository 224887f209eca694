"""Mission loading and validation: every bad input names the file and the field."""
import math
import pathlib
import shutil

import pytest

import vegasim
from vegasim import MissionError


def test_bundled_mission_loads(mission):
    assert mission.name == "vv05-like"
    assert mission.n_modes == 2
    assert list(mission.design_points) == [5, 20, 30, 40, 50, 60, 70, 80, 90]
    assert mission.value("tvc", "max_deflection") == pytest.approx(math.radians(5.7))  # deg -> rad
    # kPa deg -> Pa rad: the row of the file at Mach 2
    raw = [ln for ln in (mission.path / "qalpha_envelope.csv").read_text().splitlines() if ln.startswith("2,")]
    assert mission.qalpha_max(2.0) == pytest.approx(float(raw[0].split(",")[1]) * 1e3 * math.pi / 180)
    # every scalar carries a source
    assert all(s.strip() for s in mission.sources.values())
    for tab in mission.tables.values():
        assert all(s.strip() for s in tab.sources.values())


@pytest.fixture
def copy(tmp_path):
    src = vegasim.mission.MISSIONS_DIR / "vv05-like"
    dst = tmp_path / "m"
    shutil.copytree(src, dst)
    return dst


def edit(path: pathlib.Path, old: str, new: str):
    s = path.read_text()
    assert old in s
    path.write_text(s.replace(old, new, 1))


@pytest.mark.parametrize("old,new,match", [
    ('m_n = { value = 1800.0', 'm_nn = { value = 1800.0', r"mission.toml: field 'nozzle.m_nn': unknown field"),
    ('fairing = { value = 470.0', 'fairing = { value = -470.0', r"field 'mass.fairing'.*non-physical"),
    ('omega_n = { value = 67.8, unit = "rad/s"', 'omega_n = { value = nan, unit = "rad/s"', r"field 'tvc.omega_n'.*not finite"),
    ('tau = { value = 0.039, unit = "s"', 'tau = { value = 0.039, unit = "sec"', r"field 'delay.tau'.*unknown unit"),
    ('[controller]\nrate = ', '[controller]\nrat = ', r"field 'controller.rat'"),
    ('source = "paper Sec. 2.3: 12 ms computer + 12 ms sensors + 15 ms TVC"', 'source = " "', r"field 'delay.tau'.*empty source"),
    ('points = { value = [5.0, 20.0, 30.0', 'points = { value = [5.0, 30.0, 20.0', r"field 'design.points'.*increasing"),
])
def test_bad_toml(copy, old, new, match):
    edit(copy / "mission.toml", old, new)
    with pytest.raises(MissionError, match=match):
        vegasim.load_mission(copy)


def test_missing_field(copy):
    edit(copy / "mission.toml", 'x_ins = { value = 6.0, unit = "m", source = "estimate: avionics bay at the top of the upper composite (ESA/phys.org); axial station not public" }', "")
    with pytest.raises(MissionError, match=r"mission.toml: field 'ins.x_ins': missing"):
        vegasim.load_mission(copy)


@pytest.mark.parametrize("fname,old,new,match", [
    ("mass_properties.csv", "\n1,", "\n0,", r"mass_properties.csv: field 't': not strictly increasing"),
    ("aero.csv", "0.6,0.248,2,", "0.6,0.248,nan,", r"aero.csv: field 'CN_alpha': non-finite"),
    ("aero.csv", "0.6,0.248,2,", "0.6,0.248,-2,", r"aero.csv: field 'CN_alpha': non-physical"),
    ("aero.csv", "0.6,0.248,2,", "0.6,0.248,x,", r"aero.csv: line \d+: non-numeric"),
    ("aero.csv", "mach,CA,CN_alpha,x_cp", "mach,CA,CNalpha,x_cp", r"aero.csv: field 'CN_alpha': missing column"),
    ("bending.csv", "# omega_* [rad/s]", "# omega_one [rad/s]", r"bending.csv: field 'omega_1': no '# omega_1"),
])
def test_bad_tables(copy, fname, old, new, match):
    edit(copy / fname, old, new)
    with pytest.raises(MissionError, match=match):
        vegasim.load_mission(copy)


def test_missing_mission():
    with pytest.raises(MissionError, match="mission not found.*vv05-like"):
        vegasim.load_mission("no-such-mission")


# ---------------------------------------------------------------- physical ranges (issue 11, item 5)

def _toml_value(v) -> str:
    """A minimal TOML writer for the mission files' shapes (inline tables, lists, scalars)."""
    import json

    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def _write_toml(path: pathlib.Path, doc: dict) -> None:
    lines = []
    for sec, d in doc.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in d.items()]
    path.write_text("\n".join(lines) + "\n")


def _load_toml(path):
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    return tomllib.loads(path.read_text())


def test_toml_writer_roundtrip(copy):
    # the writer used below reproduces the bundled mission exactly (so edits are the only change)
    doc = _load_toml(copy / "mission.toml")
    _write_toml(copy / "mission.toml", doc)
    m = vegasim.load_mission(copy)
    assert m.values == vegasim.load_mission("vv05-like").values


def _fields():
    """Every scalar field of the bundled mission: the fixed schema fields and the fields its
    sections add by pattern (the [mass] items, the record-only stage lengths of [geometry])."""
    from vegasim.mission._load import _PATTERNS, _SCHEMA

    doc = _load_toml(vegasim.mission.MISSIONS_DIR / "vv05-like" / "mission.toml")
    fixed = [(sec, key) for sec, keys in _SCHEMA.items() for key in keys]
    by_pattern = [(sec, key) for sec, (pat, _) in _PATTERNS.items() if sec in _SCHEMA
                  for key in doc.get(sec, {}) if key not in _SCHEMA[sec] and pat.match(key)]
    return fixed + by_pattern


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_every_field_has_a_physical_range(copy, sign):
    # every scalar of mission.toml set to +-1e12 (in its own unit) is rejected, naming the field
    doc = _load_toml(copy / "mission.toml")
    for sec, key in _fields():
        d = {s: {k: dict(v) if isinstance(v, dict) else v for k, v in sub.items()} for s, sub in doc.items()}
        old = d[sec][key]["value"]
        d[sec][key]["value"] = [sign * 1e12] if isinstance(old, list) else sign * 1e12
        _write_toml(copy / "mission.toml", d)
        with pytest.raises(MissionError, match=rf"mission.toml: field '{sec}.{key}'") as ei:
            vegasim.load_mission(copy)
        assert "\n" not in str(ei.value)


@pytest.mark.parametrize("old,new,match", [
    # the reproductions of the issue: a unit slip on the deflection, an absurd damping, a start thrust in N x 1e6
    ('max_deflection = { value = 5.7, unit = "deg"', 'max_deflection = { value = 5.7, unit = "rad"',
     r"field 'tvc.max_deflection': value 5.7 rad must be <= 0.2617\d+ rad"),
    ('zeta = { value = 0.67035', 'zeta = { value = 100.0', r"field 'tvc.zeta'.*must be <= 1.5"),
    ('thrust_start_sl = { value = 2.3e6', 'thrust_start_sl = { value = 2.3e12', r"field 'propulsion.thrust_start_sl'"),
    # consistent within its range but not with the tables: the 25 % start-thrust cross-check
    ('thrust_start_sl = { value = 2.3e6', 'thrust_start_sl = { value = 3.5e6',
     r"field 'propulsion.thrust_start_sl'.*differs by more than 25 %"),
    ('isp_vac = { value = 280.0', 'isp_vac = { value = 320.0', r"field 'propulsion.isp_vac'.*5 %"),
    ('total_impulse_vac = { value = 240.5e6', 'total_impulse_vac = { value = 250.5e6',
     r"thrust.csv: field 'thrust_vac': impulse of the table 240.5 MN s"),
    ('x_ins = { value = 6.0', 'x_ins = { value = 31.0', r"field 'ins.x_ins'.*outside the vehicle"),
    ('sigma = { value = 0.010', 'sigma = { value = 0.040', r"field 'delay.sigma'.*not below tau"),
    ('lf_gm_dispersed = { value = 0.5', 'lf_gm_dispersed = { value = 7.0', r"field 'requirements.lf_gm_dispersed'"),
    ('m_n = { value = 1800.0', 'm_n = { value = 8000.0', r"field 'nozzle.m_n'.*inert mass"),
])
def test_ranges_and_cross_checks(copy, old, new, match):
    edit(copy / "mission.toml", old, new)
    with pytest.raises(MissionError, match=match):
        vegasim.load_mission(copy)


def test_thrust_table_times_1e6_is_rejected_by_the_impulse_check(copy, capsys):
    # issue 11 item 5: this table passed `vega mission` and `vega trajectory` died with a traceback
    _scale_column(copy / "thrust.csv", "thrust_vac", 1e6)
    with pytest.raises(MissionError, match=r"thrust.csv: field 'thrust_vac': value 2.5\d+e\+12 \(SI\) in data row 2 "
                                           r"outside the physical range"):
        vegasim.load_mission(copy)
    from vegasim.cli import main

    assert main(["trajectory", "--mission", str(copy), "--out", str(copy / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "thrust_vac" in err and not (copy / "o").exists()
    # within the range but 5 % off: the impulse cross-check with mission.toml (1 % tolerance)
    _scale_column(copy / "thrust.csv", "thrust_vac", 1.05e-6)
    with pytest.raises(MissionError, match=r"thrust.csv: field 'thrust_vac': impulse of the table 252.5\d* MN s "
                                           r"differs by more than 1 % from propulsion.total_impulse_vac = 240.5 MN s"):
        vegasim.load_mission(copy)


def _scale_column(path: pathlib.Path, col: str, factor: float = 1.0, value: float | None = None) -> None:
    import pandas as pd

    head = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
    df = pd.read_csv(path, comment="#")
    df[col] = df[col] * factor if value is None else value
    path.write_text("\n".join(head) + "\n" + df.to_csv(index=False))


@pytest.mark.parametrize("fname,col,factor,value,match", [
    ("aero.csv", "CA", -1.0, None, r"aero.csv: field 'CA': value -0.\d+ \(SI\) in data row 1 outside the physical"),
    ("bending.csv", "zeta_1", 1.0, 0.9, r"bending.csv: field 'zeta_1': modal damping 0.9"),
    ("mass_properties.csv", "x_cg", 10.0, None, r"mass_properties.csv: field 'x_cg': station .* outside the vehicle"),
    ("thrust.csv", "mdot", 2.0, None, r"thrust.csv: field 'mdot': propellant burnt by the table"),
])
def test_table_ranges(copy, fname, col, factor, value, match):
    _scale_column(copy / fname, col, factor, value)
    with pytest.raises(MissionError, match=match):
        vegasim.load_mission(copy)


def test_unused_fields_are_schema_fields():
    import fnmatch

    from vegasim.mission import UNUSED_FIELDS

    names = {f"{s}.{k}" for s, k in _fields()}
    assert {"mass.p80_propellant", "geometry.p80_length"} <= names  # the pattern fields are covered
    for pat in UNUSED_FIELDS:  # each pattern names fields the bundled mission has
        assert fnmatch.filter(names, pat), pat



# ---------------------------------------------------------------- missions as data (issue 14)

def test_mass_items_are_data_not_code(copy):
    # the [mass] items and the burning propellant are named by the mission, not by the code: the
    # bundled mission with every P80/Z23/Z9 name replaced loads to the same numbers, and its stack
    # (the one mass model) gives the same mass properties
    from vegasim.structure import load_stack

    names = {"p80_propellant": "first_grain", "p80_inert": "first_dry", "z23": "second", "z9": "third",
             "payload_avum": "upper", "p80_length": "first_length"}
    for f in ("mission.toml", "stack.csv", "stack_items.csv"):
        s = (copy / f).read_text()
        for old, new in names.items():
            s = s.replace(old, new)
        (copy / f).write_text(s)
    m, ref = vegasim.load_mission(copy), vegasim.load_mission("vv05-like")
    assert m.propellant == "first_grain" and ref.propellant == "p80_propellant"
    assert m.values["mass"] == {names.get(k, k): v for k, v in ref.values["mass"].items()}
    assert m.values["geometry"]["first_length"] == ref.values["geometry"]["p80_length"]
    a = load_stack(copy).mass_properties([0.0, 50.0, 110.0])
    b = load_stack("vv05-like").mass_properties([0.0, 50.0, 110.0])
    assert (a.to_numpy() == b.to_numpy()).all()  # the same arithmetic on the same numbers: exact


@pytest.mark.parametrize("old,new,match", [
    ('propellant = "p80_propellant"\n', '', r"mission.toml: field 'mission.propellant': missing: name the \[mass\]"),
    ('propellant = "p80_propellant"', 'propellant = "p120_propellant"',
     r"field 'mission.propellant': 'p120_propellant' is not a field of \[mass\] \(have fairing, payload_avum"),
    ('z9 = { value = 11400.0', 'Z9 = { value = 11400.0', r"field 'mass.Z9': unknown field \(expected one of "
                                                         r"\['\^\[a-z\]\[a-z0-9_\]\*\$'\]\)"),
    ('p80_length = { value = 11.71', 'p80_length = { value = 41.71', r"field 'geometry.p80_length': 41.71 m exceeds"),
])
def test_bad_mass_roles(copy, old, new, match):
    edit(copy / "mission.toml", old, new)
    with pytest.raises(MissionError, match=match):
        vegasim.load_mission(copy)


def test_nozzle_checked_against_its_stage_group(copy):
    # the moving nozzle's stage is the group of the 'nozzle' row of stack_items.csv
    edit(copy / "stack_items.csv", "nozzle,p80_inert,", "nozzle,p80_cone,")
    with pytest.raises(MissionError, match=r"stack_items.csv: field 'group': the nozzle row's group 'p80_cone'"):
        vegasim.load_mission(copy)


def test_tvc_flag_level_is_mission_data(copy):
    from vegasim.plant import actuator_parameters

    m = vegasim.load_mission(copy)
    wn0 = m.value("tvc", "omega_n")
    # the bundled level (0.10): the TVC flag at +-1 moves the bandwidth by +-10 %
    assert actuator_parameters(m, {"TVC": 1.0})[0] == pytest.approx(1.1 * wn0, rel=1e-15)
    edit(copy / "mission.toml", "omega_n_dispersion = { value = 0.10", "omega_n_dispersion = { value = 0.25")
    m = vegasim.load_mission(copy)
    assert actuator_parameters(m, {"TVC": -1.0})[0] == pytest.approx(0.75 * wn0, rel=1e-15)


def test_results_folder_per_mission(copy):
    from vegasim.cli._common import results_dir

    m = vegasim.load_mission(copy)
    # a user's own folder (issue 22: the bundled results/ is written only on purpose)
    assert results_dir(m, "margins") == pathlib.Path("vega-results/margins")  # the reference mission (by name)
    edit(copy / "mission.toml", 'name = "vv05-like"', 'name = "my launcher"')
    assert results_dir(copy, "margins") == pathlib.Path("vega-results/my_launcher/margins")
    assert results_dir(vegasim.load_mission(copy), "tune", "legacy") == pathlib.Path(
        "vega-results/my_launcher/tune/legacy")
