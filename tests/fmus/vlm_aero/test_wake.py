"""The tabulated wake (fmus/vlm_aero/wake.py) against the exact wake influence A_w.

References: ``influence.wake_influence`` (the ring-by-ring Biot–Savart assembly) and the
``wake_model="exact"`` lattice, which rebuilds A_w whenever the wake's row pattern changes.
"""

import copy
import time

import numpy as np
import pytest

from fmus.vlm_aero import StepInputs, VlmInputError, VortexLattice, state_to_arrays
from fmus.vlm_aero.biot_savart import planar_upwash
from fmus.vlm_aero.influence import wake_influence
from fmus.vlm_aero.vortex_lattice import MAX_WAKE_ROWS, TABLE_TOL
from fmus.vlm_aero.wake import (WakeTable, edge_strengths, horseshoe_upwash,
                                lagrange_weights, semi_infinite_upwash, shedding_distance)

DT, U, RHO = 5e-4, 25.0, 1.225


@pytest.fixture(scope="module")
def pair():
    """The same 8 x 8 delta wing with the table and with the exact wake."""
    return (VortexLattice.delta_wing(n_chord=8, n_span=8),
            VortexLattice.delta_wing(n_chord=8, n_span=8, wake_model="exact"))


def irregular_edges(rng, n_rows):
    """Row edges with lengths spread over two decades, some rows much shorter than the
    collocation points' distance from the shedding line."""
    rows = np.r_[1e-6, 3e-5, 4e-4, rng.uniform(2e-3, 2e-2, n_rows - 3)]
    return np.concatenate(([0.0], np.cumsum(rows)))


@pytest.mark.parametrize("make", [
    lambda: VortexLattice.delta_wing(n_chord=8, n_span=8),
    lambda: VortexLattice.tapered_wing(0.3, 0.1, 0.5, 0.4, n_chord=5, n_span=7,
                                       symmetric=False),
])
def test_edge_decomposition_equals_ring_assembly(make):
    """Σ_i R(s_i) g_i is the ring assembly A_w Γ_w, to round-off, for any offsets."""
    vl = make()
    rng = np.random.default_rng(3)
    edges = irregular_edges(rng, 60)
    wake_gamma = rng.normal(size=(60, vl.n_span))
    a_w = wake_influence(vl.lattice, edges, vl.core_radius)
    reference = a_w @ wake_gamma.reshape(-1)
    r = horseshoe_upwash(vl.lattice, edges, vl.core_radius)
    w = np.einsum("esp,es->p", r, edge_strengths(wake_gamma))
    scale = np.abs(a_w).max() * np.abs(wake_gamma).max()
    assert np.abs(w - reference).max() <= 1e-13 * scale


def test_semi_infinite_line_is_the_limit_of_a_long_segment():
    rng = np.random.default_rng(4)
    pts = rng.uniform(-1.0, 1.0, size=(50, 2))
    start = np.array([[0.1, 0.05]])
    core = 1e-3
    long = planar_upwash(pts, start, start + [1e7, 0.0], core, mirror_y=True)
    semi = semi_infinite_upwash(pts, start, core, mirror_y=True)
    # the far end adds d/(4π(d² + δ²))·(1 + cos θ_B) = O(d·1e-14) here
    np.testing.assert_allclose(semi, long, rtol=1e-9, atol=1e-12)


def test_lagrange_weights_reproduce_polynomials_and_nodes():
    u = np.array([0.0, 0.25, 1.0, 2.5, 3.75, 17.0, 40.3])
    m0, w = lagrange_weights(u, 7)
    poly = np.polynomial.Polynomial([0.3, -1.0, 0.2, 0.05, -0.01, 1e-3, -1e-4, 2e-6])
    x = m0[:, None] + np.arange(8)
    np.testing.assert_allclose((w * poly(x)).sum(axis=1), poly(u), rtol=1e-12)
    assert np.all(m0 >= 0) and np.all(u - m0 <= 4.0)       # centred (clipped near 0)
    on_node = np.isin(u, np.floor(u))
    assert np.all(np.isin(w[on_node], (0.0, 1.0)))


def test_table_interpolation_error_on_the_paper_lattice():
    """Midway between every pair of nodes (the worst place) R from the table is within
    TABLE_TOL of direct evaluation; the grid is fine near s = 0 on the scale of the
    collocation points' distance from the shedding line (0.1 mm at the delta tip)."""
    vl = VortexLattice.delta_wing()
    table = vl.wake_table()
    assert table.s_ref == pytest.approx(shedding_distance(vl.lattice))
    assert table.s_ref < 2e-4
    assert table.n_nodes < 130 and table.nbytes < 30e6
    u = np.arange(table.n_nodes - table.order - 1) + 0.5
    assert table.interpolation_error(u) < TABLE_TOL


def run(vl, state, schedule, alpha=0.05):
    """Step through ``schedule`` [(U, dt)] with a slope oscillating at about 10 Hz (the
    wake then carries a varying circulation); CL and the final state."""
    cl = []
    for speed, dt in schedule:
        slope = np.full(vl.n_panels, 0.01 * np.sin(2 * np.pi * 10.0 * (state.time + dt)))
        state, out = vl.step(state, StepInputs(speed, RHO, alpha=alpha, slope=slope), dt)
        cl.append(out.CL)
    return np.array(cl), state


SCHEDULES = {
    "speed 25 -> 26": [(U, DT)] * 5 + [(26.0, DT)] * 125,
    "dt 3e-4 from a 5e-4 wake": [(U, 3e-4)] * 130,
    "halved steps": [(U, DT)] * 5 + [(U, DT / 2)] * 4 + [(U, DT)] * 121,
    "random speeds and steps": list(zip(  # a random walk in U, a random step each time
        U + np.cumsum(np.random.default_rng(5).normal(0.0, 0.05, 130)),
        np.random.default_rng(6).uniform(1e-4, 9e-4, 130))),
}


@pytest.mark.parametrize("name", SCHEDULES)
def test_table_matches_exact_rebuild_over_histories(pair, name):
    """CL at every step within 1e-9 (relative) of the exact rebuild, Γ within 1e-10 of
    its largest value. Measured: CL ≤ 4e-11, Γ ≤ 6e-12 (a table with du = 0.4 and cubic
    interpolation gives 1e-4 and 1e-5)."""
    table_vl, exact_vl = pair
    start = table_vl.initial_state(U, DT, steady_alpha=0.05)
    cl, state = run(table_vl, start, SCHEDULES[name])
    cl_ref, state_ref = run(exact_vl, start, SCHEDULES[name])
    assert np.all(np.abs(cl_ref) > 0.02)
    assert np.abs(cl / cl_ref - 1.0).max() < 1e-9
    np.testing.assert_allclose(state.gamma, state_ref.gamma, rtol=0,
                               atol=1e-10 * np.abs(state_ref.gamma).max())
    assert np.array_equal(state.wake_edges, state_ref.wake_edges)


def test_rows_longer_than_the_wake_extend_the_table(pair):
    """A row longer than the tabulated range (U·dt > wake length) extends the table; the
    products of the old nodes are unchanged bitwise."""
    table_vl, exact_vl = pair
    state = table_vl.initial_state(U, DT, steady_alpha=0.02)
    _, out_before = table_vl.step(state, StepInputs(U, RHO, alpha=0.02), DT)
    n_before = table_vl.wake_table().n_nodes
    schedule = [(400.0, 0.01), (U, DT)]
    cl, _ = run(table_vl, state, schedule)
    cl_ref, _ = run(exact_vl, state, schedule)
    assert table_vl.wake_table().n_nodes > n_before
    np.testing.assert_allclose(cl, cl_ref, rtol=1e-8)
    _, out_after = table_vl.step(state, StepInputs(U, RHO, alpha=0.02), DT)
    assert np.array_equal(out_before.dp, out_after.dp)


def test_rows_beyond_the_table_limit_are_evaluated_directly(pair):
    """U·dt of 1e5 wake lengths: the table does not grow to it, and CL is the exact one."""
    table_vl, exact_vl = pair
    state = table_vl.initial_state(U, DT, steady_alpha=0.02)
    table_vl.wake_table()
    schedule = [(1e5 * table_vl.wake_length / 0.01, 0.01), (U, DT), (U, DT)]
    cl, _ = run(table_vl, state, schedule)
    cl_ref, _ = run(exact_vl, state, schedule)
    table = table_vl.wake_table()
    assert table.node_offsets(table.n_nodes - 1) < 2 * table.s_limit
    assert np.all(np.isfinite(cl))
    np.testing.assert_allclose(cl, cl_ref, rtol=1e-9)


@pytest.mark.parametrize("model", ["table", "exact"])
def test_steady_initial_state_is_a_fixed_point(model):
    vl = VortexLattice.delta_wing(n_chord=8, n_span=8, wake_model=model)
    state = vl.initial_state(U, DT, steady_alpha=0.02)
    s1 = state
    for _ in range(5):
        s1, out = vl.step(s1, StepInputs(U, RHO, alpha=0.02), DT)
    np.testing.assert_allclose(s1.gamma, state.gamma, rtol=1e-12)
    assert np.array_equal(s1.wake_edges, state.wake_edges)


def test_initial_wake_geometry_is_that_of_repeated_shedding():
    vl = VortexLattice.delta_wing(n_chord=6, n_span=6)
    prefilled = vl.initial_state(U, 3e-4)
    state = vl.initial_state()
    for _ in range(prefilled.n_wake_rows + 5):
        state, _ = vl.step(state, StepInputs(U, RHO), 3e-4)
    assert np.array_equal(state.wake_edges, prefilled.wake_edges)


def test_restore_and_repeat_is_bitwise_after_an_irregular_history(pair):
    table_vl, _ = pair
    _, state = run(table_vl, table_vl.initial_state(U, DT), SCHEDULES["halved steps"][:30])
    checkpoint = copy.deepcopy(state)
    before = state_to_arrays(state)
    a = StepInputs(26.0, RHO, alpha=0.02, slope=np.full(table_vl.n_panels, 0.01))
    b = StepInputs(26.0, RHO, alpha=0.02, vz=np.linspace(-0.1, 0.1, table_vl.n_panels))
    s1, o1 = table_vl.step(state, a, 3e-4)
    table_vl.step(state, b, 3e-4)                         # a subiteration with other inputs
    s2, o2 = table_vl.step(checkpoint, a, 3e-4)           # roll back and repeat
    fresh = VortexLattice.delta_wing(n_chord=8, n_span=8)
    s3, o3 = fresh.step(checkpoint, a, 3e-4)              # another instance, empty caches
    for other_state, other_out in ((s2, o2), (s3, o3)):
        assert np.array_equal(o1.dp, other_out.dp) and o1.CL == other_out.CL
        for key, value in state_to_arrays(s1).items():
            assert np.array_equal(value, state_to_arrays(other_state)[key])
    for key, value in state_to_arrays(state).items():     # the input state is untouched
        assert np.array_equal(value, before[key])
    assert not np.shares_memory(s1.wake_gamma, s2.wake_gamma)


def test_subiterations_reuse_the_wake_term(pair):
    """Repeating a step from one state with other slope/vz skips the wake product, and
    gives what a full computation gives."""
    table_vl, _ = pair
    state = table_vl.initial_state(U, DT, steady_alpha=0.02)
    reuses = table_vl.wake_term_reuses
    outs = [table_vl.step(state, StepInputs(U, RHO, alpha=0.02,
                                            slope=np.full(table_vl.n_panels, 1e-3 * k)), DT)[1]
            for k in range(4)]
    assert table_vl.wake_term_reuses == reuses + 3
    table_vl.step(state, StepInputs(U, RHO, alpha=0.02), DT * 0.5)     # other U·dt
    assert table_vl.wake_term_reuses == reuses + 3
    # a repeated step of two substeps: the first substep's term is still kept
    for alpha in (0.01, 0.02):
        s1, _ = table_vl.step(state, StepInputs(U, RHO, alpha=alpha), DT)     # kept
        table_vl.step(s1, StepInputs(U, RHO, alpha=alpha), DT)                # new
    assert table_vl.wake_term_reuses == reuses + 5
    fresh = VortexLattice.delta_wing(n_chord=8, n_span=8)
    _, ref = fresh.step(state, StepInputs(U, RHO, alpha=0.02,
                                          slope=np.full(fresh.n_panels, 3e-3)), DT)
    assert np.array_equal(outs[3].dp, ref.dp)


@pytest.mark.parametrize("speed, dt", [(1e-6, DT), (U, 1e-300), (1e-6, 1e-320),
                                       (1e200, 1e200)])
def test_too_many_wake_rows_are_refused_fast(pair, speed, dt):
    vl, _ = pair
    state = vl.initial_state(U, DT)
    for call in (lambda: vl.initial_state(speed, dt),
                 lambda: vl.step(state, StepInputs(speed, RHO), dt)):
        t0 = time.perf_counter()
        with pytest.raises(VlmInputError) as err:
            call()
        assert time.perf_counter() - t0 < 0.05
        message = str(err.value)
        parts = ("U_inf", "dt", "overflows") if speed * dt > 1e300 else (
            "U_inf", "dt", "rows", f"MAX_WAKE_ROWS = {MAX_WAKE_ROWS}")
        for part in parts:
            assert part in message


def test_largest_allowed_wake_is_accepted(pair):
    vl, _ = pair
    dt = vl.wake_length / (U * MAX_WAKE_ROWS) * 1.0001
    state = vl.initial_state(U, dt)
    assert MAX_WAKE_ROWS - 1 <= state.n_wake_rows <= MAX_WAKE_ROWS
    _, out = vl.step(state, StepInputs(U, RHO, alpha=0.02), dt)
    assert np.all(np.isfinite(out.dp))


def test_unknown_wake_model_is_refused():
    with pytest.raises(VlmInputError, match="wake_model"):
        VortexLattice.delta_wing(n_chord=4, n_span=4, wake_model="fast")


def test_wake_table_is_deterministic_per_node():
    vl = VortexLattice.delta_wing(n_chord=6, n_span=6)
    a = WakeTable(vl.lattice, vl.core_radius, 1e-3, 0.1, 7)
    b = WakeTable(vl.lattice, vl.core_radius, 1e-3, 0.1, 7)
    a.reserve(0.1)
    a.reserve(2.0)
    b.reserve(2.0)
    n = min(a.n_nodes, b.n_nodes)
    assert np.array_equal(a._values[:n * vl.n_span], b._values[:n * vl.n_span])
