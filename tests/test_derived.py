"""Derived tables that know their inputs (vegasim.derived) and the per-mission baseline rule.

Oracles: edits made by the test itself to a copy of the bundled mission, each of which must be
named in the error (field with old and new value, input table, hand edit, missing file); edits that
are not inputs (a source text, a comment line) must not make a table stale.
"""
from __future__ import annotations

import shutil

import pandas as pd
import pytest

import vegasim
from vegasim.mission import StaleError, check_derived, data_digest, fingerprint, write_derived_csv


@pytest.fixture()
def folder(tmp_path):
    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    return dst


def _write(folder, inputs=("mission.toml[ins,nozzle]", "thrust.csv")):
    df = pd.DataFrame({"t": [0.0, 1.0], "y": [2.0, 3.0]})
    return write_derived_csv(folder / "demo.csv", df, "demo", {"t": ("s", "time"), "y": ("-", "derived")}, folder,
                             inputs, by="python derive_demo.py")


def test_fresh_table_passes_and_records_its_inputs(folder):
    _write(folder)
    check_derived(folder, "demo.csv")
    fp = fingerprint(folder, ["mission.toml[ins]"])
    assert fp == {"mission.toml:ins.x_ins": [6.0, "m"]}


def test_changed_field_is_named_with_old_and_new_values(folder):
    _write(folder)
    toml = folder / "mission.toml"
    toml.write_text(toml.read_text().replace("x_ins = { value = 6.0", "x_ins = { value = 8.0"))
    with pytest.raises(StaleError, match=r"demo\.csv: derived table is stale: field 'ins\.x_ins' of mission\.toml "
                                         r"changed \(6\.0 m -> 8\.0 m\); regenerate it with `python derive_demo\.py`"):
        check_derived(folder, "demo.csv")


def test_fields_outside_the_inputs_and_sources_do_not_matter(folder):
    _write(folder)
    toml = folder / "mission.toml"
    text = toml.read_text()
    text = text.replace('fairing = { value = 470.0', 'fairing = { value = 480.0')  # [mass]: not an input
    text = text.replace("estimate: avionics bay", "estimate (reworded): avionics bay")  # a source text
    toml.write_text(text)
    thrust = folder / "thrust.csv"
    thrust.write_text("# an added comment line\n" + thrust.read_text())
    check_derived(folder, "demo.csv")


def test_changed_input_table_and_hand_edit_are_reported(folder):
    _write(folder)
    thrust = folder / "thrust.csv"
    lines = thrust.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln and not ln.startswith("#") and ln[0].isdigit())
    lines[i + 3] = lines[i + 3].replace(",", ",1", 1)
    thrust.write_text("\n".join(lines) + "\n")
    with pytest.raises(StaleError, match=r"input table thrust\.csv changed"):
        check_derived(folder, "demo.csv")
    _write(folder)
    demo = folder / "demo.csv"
    demo.write_text(demo.read_text().replace("1,3", "1,4"))
    with pytest.raises(StaleError, match="edited after it was derived"):
        check_derived(folder, "demo.csv")
    demo.unlink()
    with pytest.raises(StaleError, match="derived table is missing"):
        check_derived(folder, "demo.csv")


def test_data_digest_ignores_comments(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("# one\nx,y\n1,2\n")
    b.write_text("# other\n\nx,y\n1,2\n")
    assert data_digest(a) == data_digest(b)
    b.write_text("x,y\n1,3\n")
    assert data_digest(a) != data_digest(b)


def test_baseline_rule_missing_or_stale_says_what_to_run(folder, capsys):
    from vegasim.cli import main
    from vegasim.controller import BaselineRuleError, baseline_schedule

    m = vegasim.load_mission(folder)
    assert len(baseline_schedule(m).points) == len(m.design_points)
    toml = folder / "mission.toml"
    toml.write_text(toml.read_text().replace("m_n = { value = 1800.0", "m_n = { value = 1500.0"))
    m = vegasim.load_mission(folder)
    with pytest.raises(BaselineRuleError, match=r"field 'nozzle\.m_n' of mission\.toml changed \(1800\.0 kg -> "
                                                r"1500\.0 kg\); regenerate it with `vega baseline --search`"):
        baseline_schedule(m)
    assert main(["mission", "--mission", str(folder)]) == 2
    # the nozzle mass is an item of the stack: the bending table goes stale first
    assert "bending.csv: derived table is stale: field 'nozzle.m_n'" in capsys.readouterr().err
    (folder / "baseline_rule.csv").unlink()
    with pytest.raises(BaselineRuleError, match="no baseline rule .* run `vega baseline --search"):
        baseline_schedule(vegasim.load_mission(folder))


# ------------------------------------------------------------- tables derived from the stack
# (vegasim.stack, vegasim.bending, vegasim.loads): registered with field- and column-level inputs,
# so that exactly the tables that use an edited input go stale.

DERIVED_FROM_STACK = ("bending.csv", "mass_properties.csv", "qalpha_envelope.csv", "thrust.csv")


def test_bundled_stack_tables_are_current():
    folder = vegasim.mission.MISSIONS_DIR / "vv05-like"
    check_derived(folder, list(DERIVED_FROM_STACK))


def _stale(folder, table):
    try:
        check_derived(folder, table)
    except StaleError as exc:
        return str(exc)
    return None


def _edit(path, old, new):
    s = path.read_text()
    assert old in s, old
    path.write_text(s.replace(old, new, 1))


@pytest.mark.parametrize("fname,old,new,stale_bending,stale_mass", [
    # a public mass: both tables
    ("mission.toml", 'z9 = { value = 11400.0', 'z9 = { value = 11500.0', True, True),
    # the INS station: the modal values at the INS, not the mass properties
    ("mission.toml", 'x_ins = { value = 6.0,', 'x_ins = { value = 6.5,', True, False),
    # damping: bending only
    ("mission.toml", 'zeta_2 = { value = 0.01,', 'zeta_2 = { value = 0.02,', True, False),
    # the loads' safety factor: neither
    ("mission.toml", 'ultimate_factor = { value = 1.25,', 'ultimate_factor = { value = 1.4,', False, False),
    # a wall thickness: stiffness (bending), not mass
    ("stack.csv", "0.95,0.0054,45,", "0.95,0.0060,45,", True, False),
    # a propellant mass in the stack: both
    ("stack.csv", "900,10500,", "950,10450,", True, True),
    # what does not count: a source text, a comment line, a row note
    ("mission.toml", 'source = "estimate: Zefiro 9 gross mass class"', 'source = "estimate: edited"', False, False),
    ("stack.csv", "# name [-]: segment label", "# name [-]: segment label (edited)", False, False),
    ("stack_items.csv", '"estimate: two SABCA', '"edited: two SABCA', False, False),
])
def test_editing_stack_inputs(folder, fname, old, new, stale_bending, stale_mass):
    _edit(folder / fname, old, new)
    assert (_stale(folder, "bending.csv") is not None) is stale_bending
    assert (_stale(folder, "mass_properties.csv") is not None) is stale_mass


def test_stale_stack_table_names_the_input(folder):
    _edit(folder / "stack.csv", "0.95,0.0054,45,", "0.95,0.0060,45,")
    assert ("input table stack.csv[name,group,x_fwd,x_aft,m_struct,m_fill,radius,thickness,E,G,wall,wall_mass,"
            "wall_density,core_depth,core_density] changed") in \
        _stale(folder, "bending.csv")
    _edit(folder / "mission.toml", 'm_n = { value = 1800.0', 'm_n = { value = 1700.0')
    msg = _stale(folder, "mass_properties.csv")
    assert "field 'nozzle.m_n' of mission.toml changed (1800.0 kg -> 1700.0 kg)" in msg
    assert "regenerate it with `vega mission --derive`" in msg


def test_regenerated_stack_table_is_current(folder):
    from vegasim.structure import derive_mass_properties_table

    _edit(folder / "mission.toml", 'm_n = { value = 1800.0', 'm_n = { value = 1700.0')
    _edit(folder / "stack.csv", "p80_case,p80_inert,18.29,28.90,4401,", "p80_case,p80_inert,18.29,28.90,4501,")
    assert _stale(folder, "mass_properties.csv")
    derive_mass_properties_table(folder, by="test")
    check_derived(folder, "mass_properties.csv")
    vegasim.load_mission(folder)  # the regenerated table loads


def test_field_and_column_selectors(folder):
    from vegasim.mission import columns_digest

    fp = fingerprint(folder, ["mission.toml[ins.x_ins,structure.zeta_1]", "stack.csv[x_fwd,x_aft]"])
    assert fp["mission.toml:ins.x_ins"] == [6.0, "m"] and fp["mission.toml:structure.zeta_1"] == [0.01, "-"]
    assert fp["stack.csv[x_fwd,x_aft]"] == columns_digest(folder / "stack.csv", ["x_fwd", "x_aft"])
    assert fingerprint(folder, ["stack.csv[nope]"]) == {"stack.csv[nope]": None}  # absent column: stale
    assert fingerprint(folder, ["mission.toml[ins.nope]"]) == {"mission.toml:ins.nope": None}


def test_vega_mission_names_the_first_table_to_regenerate_and_derive_fixes_it(folder, capsys):
    """An edited INS station makes the bending table stale (reported before the baseline rule
    derived from it); `vega mission --derive` regenerates the stack-derived tables, after which
    only the baseline rule (searched by its own command) is still stale."""
    from vegasim.cli import main

    toml = folder / "mission.toml"
    toml.write_text(toml.read_text().replace("x_ins = { value = 6.0", "x_ins = { value = 8.0"))
    assert main(["mission", "--mission", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "bending.csv: derived table is stale: field 'ins.x_ins' of mission.toml changed (6.0 m -> 8.0 m)" in err
    assert main(["mission", "--mission", str(folder), "--derive"]) == 2
    out, err = capsys.readouterr()
    assert "wrote" in out and "bending.csv" in out
    assert "baseline_rule.csv: derived table is stale" in err and "vega baseline --search" in err
    check_derived(folder, ["mass_properties.csv", "bending.csv", "qalpha_envelope.csv"])


def test_a_copied_mission_is_told_to_run_its_own_script(tmp_path):
    """A mission copied from a bundled one keeps its derived.json, whose recorded command names the
    bundled folder's derive_tables.py: the stale message names the copy's own script instead."""
    dst = tmp_path / "my-launcher"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vega-c-like", dst)
    outline = dst / "outline.csv"
    lines = outline.read_text().splitlines()
    i = 1 + next(k for k, ln in enumerate(lines) if ln and not ln.startswith("#") and ln[0].isdigit())
    x, r = lines[i].split(",")[:2]  # the second station: a nose 1 % wider
    lines[i] = ",".join([x, str(float(r) * 1.01)] + lines[i].split(",")[2:])
    outline.write_text("\n".join(lines) + "\n")
    with pytest.raises(StaleError) as ei:
        check_derived(dst)
    msg = str(ei.value)
    assert f"python {dst / 'derive_tables.py'}" in msg and "missions/vega-c-like" not in msg, msg
