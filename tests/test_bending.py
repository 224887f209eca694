"""The finite-element beam of the stack (vegasim.stack, vegasim.bending).

Oracles, strongest first: the analytic free-free Euler-Bernoulli beam (roots of
cos(bL) cosh(bL) = 1 found here by root bracketing, closed-form shapes normalised here by
quadrature) and the analytic simply supported Timoshenko beam (the 2x2 frequency
determinant written out here); identities of any free-free FE model (mass orthonormality,
Phi^T K Phi = diag(omega^2), rigid modes in the null space of K and M-orthogonal to the
flexible ones, the rigid-body projections of M equal the closed-form mass properties); the
convergence rates (h^4 for Euler-Bernoulli, h^2 with shear); then the bundled tables
against a regeneration.
"""
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad
from scipy.optimize import brentq

import vegasim
from vegasim import MissionError
from vegasim.structure import (BeamModel, beam_matrices, beam_model, bending_modes, derive_bending_table,
                               free_free_modes, load_stack, track_modes)

# uniform test beam (SI): any values work, these keep the numbers readable
L_U, EI_U, M_U = 10.0, 1.0e7, 100.0


def _roots(n):
    """First n roots of cos(x) cosh(x) = 1 (free-free beam), bracketed near (k + 1/2) pi."""
    return np.array([brentq(lambda x: math.cos(x) * math.cosh(x) - 1.0, (k + 0.5) * math.pi - 0.3,
                            (k + 0.5) * math.pi + 0.3) for k in range(1, n + 1)])


def _uniform(n_el):
    x = np.linspace(0.0, L_U, n_el + 1)
    K, M = beam_matrices(x, EI_U, M_U)
    return BeamModel(x=x, K=K, M=M, EI=np.full(n_el, EI_U), m=np.full(n_el, M_U), j=np.zeros(n_el))


def _analytic_shape(bl):
    """Unit-generalised-mass free-free shape w(x) and its slope dw/dx (x from one end)."""
    b = bl / L_U
    s = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))

    def w(x):
        return np.cosh(b * x) + np.cos(b * x) - s * (np.sinh(b * x) + np.sin(b * x))

    def dw(x):
        return b * (np.sinh(b * x) - np.sin(b * x) - s * (np.cosh(b * x) + np.cos(b * x)))

    norm = math.sqrt(M_U * quad(lambda x: w(x) ** 2, 0.0, L_U, limit=200)[0])
    return (lambda x: w(x) / norm), (lambda x: dw(x) / norm)


@pytest.fixture(scope="module")
def stack():
    return load_stack("vv05-like")


def test_free_free_roots():
    # the textbook values, to the 4 decimals they are quoted with
    np.testing.assert_allclose(_roots(4), [4.7300, 7.8532, 10.9956, 14.1372], atol=5e-5)


def test_uniform_beam_frequencies_and_shapes():
    beam = _uniform(40)
    modes = free_free_modes(beam, 4)
    exact = _roots(4) ** 2 * math.sqrt(EI_U / (M_U * L_U**4))
    # Hermite cubics converge as h^4: with 40 elements the error is 1.4e-7 (mode 1) to 1.1e-5
    # (mode 4), measured; the tolerances leave a factor 3-4
    for k, rtol in enumerate((5e-7, 4e-6, 1.5e-5, 4e-5)):
        assert modes.omega[k] == pytest.approx(exact[k], rel=rtol)
    # nodal translations and slopes, relative to the mode's peak: measured 2.7e-7 (mode 1)
    # to 2.2e-5 (mode 4) with 40 elements; tolerances 3x
    for k, (bl, tol) in enumerate(zip(_roots(4), (1e-6, 6e-6, 2.4e-5, 6.5e-5))):
        w, dw = _analytic_shape(bl)
        sgn = np.sign(modes.shapes[0, k] * w(0.0))
        fe_w, fe_th = sgn * modes.shapes[0::2, k], sgn * modes.shapes[1::2, k]
        scale = np.abs(w(beam.x)).max()
        assert np.abs(fe_w - w(beam.x)).max() < tol * scale
        assert np.abs(fe_th - dw(beam.x)).max() < tol * scale * bl / L_U
        # the model's slope convention: dPsi = d/dx towards the nose = minus the FE slope
        x_mid = beam.x[17]
        assert sgn * modes.dpsi(x_mid)[k] == pytest.approx(-dw(x_mid), rel=1e-4, abs=1e-9)


def test_convergence_rate_h4():
    """Frequency error of modes 1-3 versus the number of elements: slope 4 on log-log."""
    exact = _roots(3) ** 2 * math.sqrt(EI_U / (M_U * L_U**4))
    errs = np.array([free_free_modes(_uniform(n), 3).omega / exact - 1 for n in (8, 16, 32)])
    rates = np.log2(errs[:-1] / errs[1:])
    # measured 3.42-3.99 (the coarse pair of mode 2 is still pre-asymptotic); theory 4
    assert np.all(rates[-1] > 3.8) and np.all(rates[-1] < 4.2), rates
    assert np.all(errs > 0)  # consistent mass: the FE frequencies bound the exact ones from above


def test_shear_rigid_element_is_the_classical_one():
    """kGA -> inf: the Timoshenko element's stiffness and consistent mass are the textbook
    Euler-Bernoulli matrices (m' L/420 [156 22L 54 -13L; ...], rotary j/(30 L) [36 3L ...])."""
    Le, m, j, EI = 0.7, 3.0, 2.0, 5.0
    x = np.array([0.0, Le])
    for kGA in (None, np.inf):
        K, M = beam_matrices(x, EI, m, j, kGA=kGA)
        Kc = EI / Le**3 * np.array([[12, 6 * Le, -12, 6 * Le], [6 * Le, 4 * Le**2, -6 * Le, 2 * Le**2],
                                    [-12, -6 * Le, 12, -6 * Le], [6 * Le, 2 * Le**2, -6 * Le, 4 * Le**2]])
        Mc = m * Le / 420 * np.array([[156, 22 * Le, 54, -13 * Le], [22 * Le, 4 * Le**2, 13 * Le, -3 * Le**2],
                                      [54, 13 * Le, 156, -22 * Le], [-13 * Le, -3 * Le**2, -22 * Le, 4 * Le**2]])
        Mc += j / (30 * Le) * np.array([[36, 3 * Le, -36, 3 * Le], [3 * Le, 4 * Le**2, -3 * Le, -Le**2],
                                        [-36, -3 * Le, 36, -3 * Le], [3 * Le, -Le**2, -3 * Le, 4 * Le**2]])
        np.testing.assert_allclose(K, Kc, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(M, Mc, rtol=1e-13, atol=1e-15)


def test_simply_supported_timoshenko_beam():
    """Shear and rotary inertia: modes 1-3 of a simply supported uniform Timoshenko beam
    against the analytic frequencies, and the h^2 convergence of shear-flexible elements."""
    j, kGA = M_U * 0.5**2 / 2, 5.0e6  # thin tube of radius 0.5 m; phi = 0.24 over the beam

    def exact(n):
        # w = W sin(a x), psi = P cos(a x) in kGA (w'' - psi') + m' w2 w = 0,
        # EI psi'' + kGA (w' - psi) + j w2 psi = 0: a quadratic in w2, the flexural root is the lower
        a = n * math.pi / L_U
        A, B = M_U * j, -(M_U * (EI_U * a * a + kGA) + j * kGA * a * a)
        C = kGA * a * a * (EI_U * a * a + kGA) - (kGA * a) ** 2
        return math.sqrt((-B - math.sqrt(B * B - 4 * A * C)) / (2 * A))

    ex = np.array([exact(n) for n in (1, 2, 3)])
    errs = []
    for n_el in (16, 32, 64):
        x = np.linspace(0.0, L_U, n_el + 1)
        K, M = beam_matrices(x, EI_U, M_U, j, kGA=kGA)
        keep = [i for i in range(2 * n_el + 2) if i not in (0, 2 * n_el)]  # w = 0 at both ends
        w2 = scipy.linalg.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True)[:3]
        errs.append(np.sqrt(w2) / ex - 1)
    errs = np.array(errs)
    # 64 elements: measured 1.6e-5, 1.7e-4, 5.6e-4 (the shear strain is constant per element);
    # shear lowers mode 3 by 23 % here, so the check is far from the Euler-Bernoulli answer
    assert np.all(errs[-1] > 0) and np.all(errs[-1] < [5e-5, 5e-4, 1.5e-3])
    rates = np.log2(errs[:-1] / errs[1:])
    assert np.all(np.abs(rates - 2.0) < 0.05), rates
    eb = (np.arange(1, 4) * math.pi / L_U) ** 2 * math.sqrt(EI_U / M_U)
    assert ex[2] < 0.8 * eb[2]


def test_orthonormality_and_rigid_modes(stack):
    beam = beam_model(stack, 50.0)
    modes = free_free_modes(beam, 5)
    phi, M, K = modes.shapes, beam.M, beam.K
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(5), atol=1e-10)  # round-off of eigh
    np.testing.assert_allclose(phi.T @ K @ phi, np.diag(modes.omega**2), atol=1e-8 * modes.omega[-1] ** 2)
    R = beam.rigid_modes(x_ref=20.0)
    # rigid translation and rotation: no strain energy (null space of K to round-off)...
    assert np.abs(K @ R).max() < 1e-12 * np.abs(K).max() * np.abs(R).max()
    # ...and free-free modes carry no linear or angular momentum
    Rn = R / np.sqrt(np.diag(R.T @ M @ R))
    assert np.abs(phi.T @ M @ Rn).max() < 1e-9
    # the rigid pair found by eigh sits at zero frequency (round-off of omega^2 only)
    assert np.all(modes.rigid_omega**2 < 1e-8 * modes.omega[0] ** 2)


@pytest.mark.parametrize("t", [0.0, 50.0, 110.0])
def test_beam_mass_equals_mass_properties(stack, mission, t):
    """One mass model: the rigid-body projections of the FE mass matrix are the mass properties."""
    beam = beam_model(stack, t)
    R = beam.rigid_modes(x_ref=0.0)
    m = R[:, 0] @ beam.M @ R[:, 0]
    x_cg = (R[:, 0] @ beam.M @ R[:, 1]) / m
    I_yy = R[:, 1] @ beam.M @ R[:, 1] - m * x_cg**2
    mp = stack.mass_properties(t).iloc[0]
    # consistent mass integrates linear and quadratic rigid fields exactly: round-off only
    assert (m, x_cg, I_yy) == pytest.approx((mp.m, mp.x_cg, mp.I_yy), rel=1e-10)
    # the bundled table is this model, printed with 8 significant digits
    tab = mission.tables["mass_properties"]
    i = int(np.argmin(np.abs(tab["t"] - t)))
    assert (tab["m"][i], tab["x_cg"][i], tab["I_yy"][i]) == pytest.approx((m, x_cg, I_yy), rel=1e-7)
    # and the public liftoff mass of mission.toml
    if t == 0.0:
        assert m == pytest.approx(sum(mission.values["mass"].values()), rel=1e-12)


def test_beam_stiffness_from_segments(stack):
    beam = beam_model(stack, 0.0)
    mid = 0.5 * (beam.x[1:] + beam.x[:-1])
    for s in stack.segments:
        sel = (mid > s.x_fwd) & (mid < s.x_aft)
        assert sel.any()
        np.testing.assert_allclose(beam.EI[sel], math.pi * s.radius**3 * s.thickness * s.E, rtol=1e-14)


def test_mesh_convergence_of_the_stack(stack):
    """The bundled element length (0.125 m) against 0.25 m at max-Q time: with the h^2 rate
    of shear-flexible elements the bundled error is about 1/3 of the change between them."""
    coarse, bundled = (free_free_modes(beam_model(stack, 50.0, h), 2) for h in (0.25, None))
    # measured change 1e-5 (omega_1) to 1.4e-4 (modal values): the bundled mesh is within
    # ~5e-5 of the converged beam (mission.toml structure.element_length quotes this study)
    np.testing.assert_allclose(coarse.omega, bundled.omega, rtol=2e-4)
    s = np.sign(coarse.psi(stack.x_ins) * bundled.psi(stack.x_ins))
    for x in (stack.x_pvp, stack.x_ins):
        np.testing.assert_allclose(s * coarse.psi(x), bundled.psi(x), rtol=4e-4)
        np.testing.assert_allclose(s * coarse.dpsi(x), bundled.dpsi(x), rtol=4e-4)
    # shear flexibility matters here: the shear-rigid beam is 4 % (mode 1) and 17 % (mode 2) stiffer
    import dataclasses

    rigid = dataclasses.replace(stack, segments=tuple(dataclasses.replace(s, G=math.nan) for s in stack.segments))
    eb = free_free_modes(beam_model(rigid, 50.0), 2)
    assert np.all(eb.omega > 1.03 * bundled.omega) and eb.omega[1] > 1.15 * bundled.omega[1]


def test_track_modes_recovers_order_and_sign():
    """Candidates shuffled and negated: the tracker finds them back by MAC."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(12, 12))
    M = A @ A.T + 12 * np.eye(12)
    Lc = np.linalg.cholesky(M)
    Q, _ = np.linalg.qr(rng.normal(size=(12, 6)))
    phi = np.linalg.solve(Lc.T, Q)  # M-orthonormal columns
    perm, signs = np.array([3, 0, 5, 1, 4, 2]), np.array([1, -1, -1, 1, 1, -1])
    cand = phi[:, perm] * signs + 1e-3 * rng.normal(size=(12, 6))
    order, sel, mac = track_modes(phi[:, :3], cand, M)
    np.testing.assert_array_equal(order, [np.where(perm == i)[0][0] for i in range(3)])
    np.testing.assert_allclose(sel, phi[:, :3], atol=1e-2)
    assert 0.99 < mac <= 1.0


def test_bending_table_is_tracked_and_smooth(mission):
    tab = mission.tables["bending"]
    assert mission.n_modes == 2
    for c in ("omega", "psi_pvp", "dpsi_pvp", "psi_ins", "dpsi_ins"):
        for i in (1, 2):
            y = tab[f"{c}_{i}"]
            # one second of burn moves any modal value by < 3 % (a swap or sign flip would be ~200 %)
            assert np.all(np.abs(np.diff(y)) < 0.03 * np.abs(y).max()), (c, i)
    assert np.all(tab["psi_ins_1"] > 0) and np.all(tab["psi_ins_2"] > 0)  # sign convention at t = 0, kept
    assert np.all(tab["omega_2"] > tab["omega_1"])
    # the propellant burns away: both frequencies rise
    assert np.all(np.diff(tab["omega_1"]) > 0) and np.all(np.diff(tab["omega_2"]) > 0)


def _compare_with_bundled(mission, df):
    tab = mission.tables["bending"]
    n = len(df)
    for c in df.columns:
        np.testing.assert_allclose(tab[c][:n], df[c], rtol=1e-7, atol=1e-15, err_msg=c)  # 8 printed digits


def test_bundled_bending_table_first_seconds(mission, stack):
    """The first rows of bending.csv against the beam (tracking from t = 0 as in the table)."""
    _compare_with_bundled(mission, bending_modes(stack, t=[0.0, 1.0, 2.0, 3.0]).to_pandas())


@pytest.mark.slow
def test_bundled_bending_table_equals_a_regeneration(mission):
    _compare_with_bundled(mission, derive_bending_table("vv05-like", write=False))


def test_linearise_uses_the_beam(mission):
    """The model reads the FE modes: the bending poles of the linear model sit at omega_i with zeta_i."""
    tab = mission.tables["bending"]
    G = vegasim.linearise(mission, 50.0, modes=2)
    poles = np.linalg.eigvals(G.A)
    fl = poles[np.abs(poles.imag) > 15]
    i = int(np.argmin(np.abs(tab["t"] - 50.0)))
    np.testing.assert_allclose(np.sort(np.abs(fl))[::2], [tab["omega_1"][i], tab["omega_2"][i]], rtol=1e-9)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("fname,old,new,match", [
    ("stack.csv", "avum_adapter,payload_avum,5.90,7.18,1400,0,0.95,0.004,", "avum_adapter,payload_avum,5.90,7.18,1400,0,0.95,0,",
     r"stack.csv: field 'thickness': non-positive stiffness .* \(avum_adapter\)"),
    ("stack.csv", "0.95,0.004,52,20,,", "0.95,0.004,-52,20,,",
     r"stack.csv: field 'E': non-positive stiffness"),
    ("stack.csv", "is23,z23,11.00,11.60,", "is23,z23,11.00,11.00,", r"stack.csv: field 'x_aft': zero length .*is23"),
    ("stack.csv", "z23,z23,11.60,17.49,", "z23,z23,11.70,17.49,", r"stack.csv: field 'x_fwd': .*z23.*\(gap"),
    ("stack.csv", "z23,z23,11.60,17.49,", "z23,z23,11.50,17.49,", r"stack.csv: field 'x_fwd': .*z23.*\(overlap"),
    ("stack.csv", "1850,24000,", "1850,23000,", r"field 'group': group 'z23' adds up to 25000.000 kg"),
    ("stack.csv", "is12,p80_inert,", "is12,p80_inerts,", r"stack.csv: field 'group': 'p80_inerts'"),
    ("stack.csv", "0.95,0.0054,45,", "0.95,0.0054,x,", r"stack.csv: field 'E': non-numeric value 'x'.*\(z9\)"),
    ("stack.csv", "0.95,0.0054,45,9.4,", "0.95,0.0054,45,-9.4,", r"stack.csv: field 'G': negative shear modulus"),
    ("stack.csv", "# E [GPa]:", "# E [GPascal]:", r"stack.csv: field 'E': unknown unit"),
    ("stack_items.csv", "p80_tvc_equipment,p80_inert,29.40,29.40,", "p80_tvc_equipment,p80_inert,29.40,31.0,",
     r"stack_items.csv: field 'x_attach': .*off the spine"),
    ("stack_items.csv", "nozzle,p80_inert,,,,,", "nozzle,p80_inert,,,1800,,",
     r"stack_items.csv: field 'mass': leave the nozzle row's numbers blank"),
    ("mission.toml", 'x_ins = { value = 6.0,', 'x_ins = { value = 5.0,', r"field 'ins.x_ins': the INS at 5 m is off"),
    ("mission.toml", 'grain_outer_radius = { value = 1.45,', 'grain_outer_radius = { value = 1.2,',
     r"field 'structure.grain_outer_radius': the grain .* does not fit"),
    ("mission.toml", 'zeta_2 = { value = 0.01,', 'zeta_3 = { value = 0.01,', r"field 'structure.zeta_1': give the"),
    ("mission.toml", 'zeta_2 = { value = 0.01,', 'zeta_two = { value = 0.01,',
     r"field 'structure.zeta_two': unknown field"),
    ("mission.toml", 'element_length = { value = 0.125,', 'element_length = { value = -0.125,',
     r"field 'structure.element_length'.*non-physical"),
])
def test_bad_stack_input(mission_copy, edit, fname, old, new, match):
    edit(mission_copy / fname, old, new)
    with pytest.raises(MissionError, match=match) as exc:
        load_stack(mission_copy)
    assert "\n" not in str(exc.value)  # one line


def _with_ei_column(folder, values):
    """Add an EI column to the copy's stack.csv: ``{segment: EI}``, 0 elsewhere."""
    import csv
    import io

    p = folder / "stack.csv"
    lines = p.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")] + ["# EI [N m^2]: test"]
    rows = list(csv.reader(io.StringIO("\n".join(ln for ln in lines if not ln.startswith("#")))))
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(rows[0][:-1] + ["EI", "source"])
    for r in rows[1:]:
        w.writerow(r[:-1] + [repr(values.get(r[0], 0))] + r[-1:])
    p.write_text("\n".join(head) + "\n" + out.getvalue())


def test_bad_ei_column(mission_copy):
    _with_ei_column(mission_copy, {"z9": -1e9})
    with pytest.raises(MissionError, match=r"stack.csv: field 'EI': non-positive stiffness -1e\+09 N m\^2 .*z9"):
        load_stack(mission_copy)


def test_ei_column_overrides_the_tube(mission_copy):
    _with_ei_column(mission_copy, {"z9": 7.5e8})
    st = load_stack(mission_copy)
    assert next(s for s in st.segments if s.name == "z9").EI == 7.5e8
    ref = next(s for s in load_stack("vv05-like").segments if s.name == "z23")
    assert next(s for s in st.segments if s.name == "z23").EI == ref.EI  # 0 = from r, t, E


def test_missing_structure_section(mission_copy):
    s = (mission_copy / "mission.toml").read_text()
    a, b = s.index("[structure]"), s.index("[tvc]")
    (mission_copy / "mission.toml").write_text(s[:a] + s[b:])
    vegasim.load_mission(mission_copy)  # the mission itself still loads (the section is optional)...
    with pytest.raises(MissionError, match=r"mission.toml: field 'structure': missing section"):
        load_stack(mission_copy)  # ...but the beam needs it


def test_mode_count_limits(mission_copy, edit, stack):
    with pytest.raises(ValueError, match=r"n_modes = 3: mission.toml \[structure\] gives the damping of 2 modes"):
        bending_modes(stack, t=[0.0], n_modes=3)
    with pytest.raises(ValueError, match=r"n_modes = 9: the mesh \(3 nodes\) has only 4 flexible modes"):
        free_free_modes(_uniform(2), 9)
    # through the mission: 40 modes asked of a mesh coarsened to its breakpoints (14 nodes)
    zetas = "".join(f'zeta_{k} = {{ value = 0.01, unit = "-", source = "test" }}\n' for k in range(3, 41))
    edit(mission_copy / "mission.toml", "\n[tvc]", "\n" + zetas + "\n[tvc]")
    edit(mission_copy / "mission.toml", 'element_length = { value = 0.125,', 'element_length = { value = 100.0,')
    with pytest.raises(ValueError, match=r"n_modes = 40: the mesh \(\d+ nodes\) has only \d+ flexible modes; refine "
                                         r"structure.element_length"):
        bending_modes(load_stack(mission_copy), t=[0.0])
