"""The coupling loop against Python stand-in participants with known answers.

The stand-ins are linear, so every coupled step has an exact monolithic solution, found
here by solving the step's linear system directly: "aero" returns p = f(t) − K_a u_z −
c_a v_z, "structure" is an implicit-Euler mass-spring-damper per node, u_z(t+h) from
M (v − v_n)/h + C v + K u = G p. Gauss–Seidel without relaxation diverges for the
stiff coupling used (spectral radius > 1), so the schemes have something to do.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from master.coupling.engine import CoupledRun, Coupling, CouplingSettings, TimeGrid
from master.errors import CouplingError
from master.fmi.participants import FunctionParticipant

N = 6
RNG = np.random.default_rng(7)
K_A = 0.6 * np.eye(N) + 0.08 * RNG.standard_normal((N, N))   # aero stiffness, Pa/m
C_A = 0.05                                                    # aero damping, Pa s/m
MASS, DAMP, STIFF = 1e-3, 0.02, 1.0                           # per node
G = 2.2 * np.eye(N) + 0.2 * RNG.standard_normal((N, N))     # load distribution


def forcing(t: float) -> np.ndarray:
    return np.sin(2 * np.pi * 3.0 * t + np.arange(N))


def aero_step(state, inputs, t, h):
    uz, vz = inputs["uz"], inputs["vz"]
    p = forcing(t + h) - K_A @ uz - C_A * vz
    return dict(state), {"p": p, "lift": float(p.sum()), "CL": 0.0}


def structure_step(state, inputs, t, h, discard=None):
    if discard is not None and discard(t, h):
        return None
    uz_n, vz_n = state["uz"], state["vz"]
    # implicit Euler, v = (u - u_n)/h: (M/h^2 + C/h + K) u = G p + (M/h^2 + C/h) u_n + M/h v_n
    a = MASS / h ** 2 + DAMP / h + STIFF
    u = (G @ inputs["p"] + (MASS / h ** 2 + DAMP / h) * uz_n + MASS / h * vz_n) / a
    v = (u - uz_n) / h
    acc = (v - vz_n) / h
    new = {"uz": u, "vz": v}
    out = {"uz": u, "vz": v, "az": acc, "tip_ux": 0.0, "tip_uy": 0.0, "tip_uz": float(u[0]),
           "tip_vz": float(v[0]), "tip_az": float(acc[0])}
    return new, out


def exact_step(uz_n, vz_n, t, h):
    """The monolithic solution of one step (both stand-ins solved together)."""
    a = MASS / h ** 2 + DAMP / h + STIFF
    # a u = G (f - K_A u - C_A (u - u_n)/h) + (M/h^2 + C/h) u_n + M/h v_n
    lhs = a * np.eye(N) + G @ K_A + (C_A / h) * G
    rhs = G @ (forcing(t + h) + C_A / h * uz_n) + (MASS / h ** 2 + DAMP / h) * uz_n \
        + MASS / h * vz_n
    u = np.linalg.solve(lhs, rhs)
    return u, (u - uz_n) / h


def make_participants(discard=None):
    zero = np.zeros(N)
    aero = FunctionParticipant("aero", aero_step, {}, {"p": forcing(0.0), "lift": 0.0,
                                                       "CL": 0.0})
    structure = FunctionParticipant(
        "structure", lambda s, i, t, h: structure_step(s, i, t, h, discard),
        {"uz": zero, "vz": zero},
        {"uz": zero, "vz": zero, "az": zero, "tip_ux": 0.0, "tip_uy": 0.0, "tip_uz": 0.0,
         "tip_vz": 0.0, "tip_az": 0.0})
    return aero, structure


def gauss_seidel_spectral_radius(h: float) -> float:
    a = MASS / h ** 2 + DAMP / h + STIFF
    jac = -(G @ K_A + (C_A / h) * G) / a          # d u_tilde / d u (v depends on u too)
    return float(max(abs(np.linalg.eigvals(jac))))


H = 1e-2


def run(method: str, steps: int = 20, tol: float = 1e-8, **kw):
    aero, structure = make_participants(kw.pop("discard", None))
    settings = CouplingSettings(method=method, tol=tol, floors=(1e-14, 1e-12, 1e-12),
                                max_subiterations=kw.pop("max_subiterations", 60), **kw)
    coupling = Coupling(aero, structure, N, settings)
    coupling.start()
    loop = CoupledRun(coupling, h0=H)
    uz, vz = np.zeros(N), np.zeros(N)
    errors = []
    for _ in range(steps):
        t = loop.t
        record = loop.step(25.0)
        uz, vz = exact_step(uz, vz, t, record.h)
        errors.append(np.abs(structure.get("uz") - uz).max() / np.abs(uz).max())
        uz, vz = structure.get("uz"), structure.get("vz")
    return coupling, loop, np.array(errors)


def test_plain_gauss_seidel_would_diverge():
    assert gauss_seidel_spectral_radius(H) > 1.1


@pytest.mark.parametrize("method", ["constant", "aitken", "iqn-ils"])
def test_each_scheme_reaches_the_monolithic_solution(method):
    kw = {"relaxation": 0.3} if method == "constant" else {}
    coupling, loop, errors = run(method, **kw)
    # the change criterion at tol 1e-8 leaves an error of order tol x contraction factor
    assert errors.max() < 1e-6, errors.max()
    assert coupling.stats.rejections == 0



def test_the_residual_criterion_reaches_the_monolithic_solution_a_pass_sooner():
    """Under the residual criterion the iterate's residual decides: it is converged as soon
    as x_k is, where the change criterion needs one more pass to see the change vanish (and
    p's change, which measures the previous iterate, would need it too)."""
    change, _, change_errors = run("iqn-ils", tol=1e-8)
    residual, _, residual_errors = run("iqn-ils", tol=1e-8, criterion="residual")
    assert residual_errors.max() < 1e-6, residual_errors.max()
    assert residual.stats.rejections == 0
    per_step = {name: c.stats.iterations / c.stats.steps
                for name, c in (("change", change), ("residual", residual))}
    assert per_step["residual"] <= per_step["change"] - 0.5, per_step

def test_iqn_ils_needs_fewer_subiterations_than_constant_relaxation():
    iters = {}
    for method in ("constant", "aitken", "iqn-ils"):
        coupling, _, _ = run(method, **({"relaxation": 0.3} if method == "constant" else {}))
        iters[method] = coupling.stats.iterations / coupling.stats.steps
    assert iters["iqn-ils"] < iters["aitken"] < iters["constant"], iters
    # N = 6 unknown pairs: a linear problem converges in about rank + 1 passes, and
    # reusing earlier windows does better
    assert iters["iqn-ils"] <= N + 2, iters


def test_explicit_takes_one_pass_and_is_first_order_off():
    coupling, _, errors = run("explicit", steps=5)
    assert coupling.stats.iterations == coupling.stats.steps == 5
    assert errors.max() > 1e-3                     # uncoupled error: not converged


def test_error_follows_the_tolerance():
    errors = [run("iqn-ils", steps=10, tol=tol)[2].max() for tol in (1e-4, 1e-6, 1e-8)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] < 1e-4 and errors[2] < 1e-6


def test_a_discarded_step_is_retried_at_half_size():
    # the structure refuses full steps in [0.05, 0.08): the loop halves, then grows back
    discard = lambda t, h: 0.05 - 1e-12 <= t < 0.08 and h > 0.6 * H  # noqa: E731
    coupling, loop, _ = run("iqn-ils", steps=12, discard=discard, grow_after=2)
    hs = [r.h for r in loop.records]
    assert min(hs) == H / 2
    assert sum(r.rejections for r in loop.records) >= 1
    assert hs[-1] == H                               # grew back
    # the drift-free grid: every time is an exact multiple of the smallest step
    ticks = [r.t / (H / 2) for r in loop.records]
    assert all(abs(x - round(x)) < 1e-9 for x in ticks)


def test_below_the_minimum_step_the_run_stops_with_the_state_saved(tmp_path):
    aero, structure = make_participants(discard=lambda t, h: t >= 0.03 - 1e-12)
    coupling = Coupling(aero, structure, N, CouplingSettings(max_halvings=3))
    coupling.start()
    saved = tmp_path / "last.state"

    def on_failure(t, norms):
        token = structure.save()
        saved.write_bytes(structure.serialize(token))
        return str(saved)

    loop = CoupledRun(coupling, h0=H, on_failure=on_failure)
    with pytest.raises(CouplingError, match=r"t = 0\.03 s.*halved 3 times.*" + str(saved)) as err:
        for _ in range(10):
            loop.step(20.0)
    assert "first attempt" not in str(err.value)         # the same failure at every size
    assert saved.is_file()
    assert loop.t == pytest.approx(0.03)


def test_a_step_that_fails_otherwise_when_halved_reports_its_first_failure():
    """The structure refuses every step from t = 0.03 s, and the aero refuses the
    smallest steps for a reason of its own: the error gives both, the first as the
    cause."""
    _, structure = make_participants(discard=lambda t, h: t >= 0.03 - 1e-12)
    small = FunctionParticipant(
        "aero", lambda s, i, t, h: None if h < H / 3 else aero_step(s, i, t, h), {},
        {"p": forcing(0.0), "lift": 0.0, "CL": 0.0})
    coupling = Coupling(small, structure, N, CouplingSettings(max_halvings=3))
    coupling.start()
    loop = CoupledRun(coupling, h0=H)
    with pytest.raises(CouplingError, match=r"and still aero discarded the step: .*; the first "
                       r"attempt \(h = 0\.01 s\) failed because structure discarded"):
        for _ in range(10):
            loop.step(20.0)


def test_non_convergence_triggers_rejection():
    # two subiterations cannot meet 1e-12 with constant relaxation: the step is halved
    # until max_halvings and the run stops with every field's residual named
    aero, structure = make_participants()
    settings = CouplingSettings(method="constant", tol=1e-12, relaxation=0.3,
                                max_subiterations=2, max_halvings=2)
    coupling = Coupling(aero, structure, N, settings)
    coupling.start()
    with pytest.raises(CouplingError, match=r"not converged in 2 subiterations.*uz .*vz .*p "):
        CoupledRun(coupling, h0=H).step(20.0)


def test_time_grid_is_drift_free():
    grid = TimeGrid(0.0, 1e-3, 4)
    for _ in range(10000):
        grid.advance()
    assert grid.t == 10.0                   # t = n * delta, not a sum of 10000 steps
    assert math.isclose(grid.time_at(5 * 16), 5e-3)


@pytest.mark.parametrize("bad, match", [
    ({"tol": 0.0}, "tol"), ({"tol": -1e-6}, "tol"), ({"method": "newton"}, "method"),
    ({"max_subiterations": 0}, "max_subiterations"),
    ({"min_iterations": 5, "max_subiterations": 3}, "min_iterations"),
    ({"criterion": "energy"}, "criterion"), ({"relaxation": 1.5}, "relaxation"),
])
def test_bad_settings_are_refused(bad, match):
    with pytest.raises(CouplingError, match=match):
        CouplingSettings(**bad)


def test_a_run_that_only_limps_on_stops_as_stalled():
    """Every full-size attempt refused (the step then succeeds at half the size, grows
    back after 8 successes and is refused again): the run never reaches the smallest
    step, but it must stop once the rejections pile up."""
    from types import SimpleNamespace

    from master.coupling.engine import CoupledRun, CouplingSettings
    from master.errors import CouplingError

    attempts = []

    def try_step(t, h, U):
        attempts.append(h)
        ok = h < 0.9e-3
        outputs = {c: 0.0 for c in ("tip_ux", "tip_uy", "tip_uz", "tip_vz", "tip_az")}
        return ok, 2, {"uz": 1e-9, "reason": "refused"}, dict(outputs, lift=0.0)

    settings = CouplingSettings(stall_limit=10, stall_window=100)
    saved = []
    run = CoupledRun(SimpleNamespace(settings=settings, try_step=try_step), h0=1e-3,
                     on_failure=lambda t, norms: saved.append(t) or "failure_state")
    with pytest.raises(CouplingError, match=r"stalled at t = .* 10 rejected attempts "
                                            r"within the last 73 accepted steps") as info:
        run.run_until(1.0, lambda t: 20.0)
    assert len(run.records) == 72 and len(saved) == 1    # 9 cycles of refusal + 8 steps
    # the message says why the steps were refused (the last refusal's reason)
    assert "; the last refused attempt (t = " in str(info.value)
    assert "h = 0.001 s): refused; last accepted state saved in failure_state" in \
        str(info.value)
    with pytest.raises(CouplingError, match="stall_limit"):
        CouplingSettings(stall_limit=0)


def test_a_run_that_advances_only_at_small_steps_stops_as_stalled():
    """Every attempt above an eighth of the step refused: few rejections, but the run
    advances too slowly to finish."""
    from types import SimpleNamespace

    from master.coupling.engine import CoupledRun, CouplingSettings
    from master.errors import CouplingError

    def try_step(t, h, U):
        outputs = {c: 0.0 for c in ("tip_ux", "tip_uy", "tip_uz", "tip_vz", "tip_az")}
        return h < 0.1e-3, 2, {"uz": 1e-9, "reason": "refused"}, dict(outputs, lift=0.0)

    settings = CouplingSettings(stall_window=50, grow_after=1000)
    run = CoupledRun(SimpleNamespace(settings=settings, try_step=try_step), h0=1e-3)
    with pytest.raises(CouplingError, match=r"the last 50 accepted steps advanced 0.00313 s"
                                            r", under 1/8 of 0.05 s"):
        run.run_until(1.0, lambda t: 20.0)
    assert len(run.records) == 49


# ------------------------------------------------------------------ what experiments use
def _fresh_run(**settings):
    aero, structure = make_participants()
    coupling = Coupling(aero, structure, N, CouplingSettings(method="iqn-ils", tol=1e-8,
                                                             **settings))
    coupling.start()
    return aero, structure, coupling, CoupledRun(coupling, h0=H)


def test_take_records_hands_over_the_accepted_steps_once():
    _, _, _, loop = _fresh_run()
    first = [loop.step(20.0) for _ in range(3)]
    taken = loop.take_records()
    assert taken == first
    assert loop.take_records() == []
    loop.run_until(5 * H, lambda t: 20.0)
    assert [round(r.t / H) for r in loop.take_records()] == [4, 5]


def test_a_restored_checkpoint_continues_bitwise_like_the_uninterrupted_run():
    aero, structure, coupling, loop = _fresh_run()
    for _ in range(7):
        loop.step(20.0)
    tokens = (aero.save(), structure.save())
    blobs = [p.serialize(tok) for p, tok in zip((aero, structure), tokens)]
    arrays = loop.checkpoint()
    assert set(arrays) >= {"grid", "stall", "uz", "vz", "az", "p", "h"}
    np.testing.assert_array_equal(arrays["grid"], [7 * loop.grid.unit, 0, 7])
    loop.take_records()
    coupling.reset_acceleration()
    whole = [loop.step(20.0) for _ in range(6)]

    # a new run, as a resume builds it: participants from their blobs, then restore
    aero2, structure2 = make_participants()
    for participant, blob in zip((aero2, structure2), blobs):
        token = participant.deserialize(blob)
        participant.restore(token)
        participant.free(token)
    coupling2 = Coupling(aero2, structure2, N, coupling.settings)
    loop2 = CoupledRun(coupling2, h0=H)
    loop2.restore({k: np.array(v) for k, v in arrays.items()})
    assert loop2.t == loop.grid.time_at(7 * loop.grid.unit)
    resumed = [loop2.step(20.0) for _ in range(6)]
    for a, b in zip(whole, resumed):
        assert (a.t, a.h, a.iterations, a.residuals, a.tips) == \
            (b.t, b.h, b.iterations, b.residuals, b.tips)
    np.testing.assert_array_equal(structure.get("uz"), structure2.get("uz"))
    # a checkpoint written before the stall window was kept restores as well
    old = {k: v for k, v in arrays.items() if k != "stall"}
    CoupledRun(Coupling(*make_participants(), N, coupling.settings), h0=H).restore(old)


def test_the_external_pressure_hook_loads_the_structure():
    """The hook given to the constructor is added to the aero pressure the structure gets,
    taken at the end of the step (here a uniform 0.3 Pa from t = 1.5 h on)."""
    added = []
    aero, structure = make_participants()
    original = structure.set_inputs

    def set_inputs(inputs):
        added.append(np.asarray(inputs["p"]) - aero.get("p"))
        original(inputs)

    structure.set_inputs = set_inputs
    coupling = Coupling(aero, structure, N, CouplingSettings(method="explicit"),
                        external_pressure=lambda t: 0.3 if t > 1.5 * H else 0.0)
    coupling.start()
    loop = CoupledRun(coupling, h0=H)
    for _ in range(3):
        loop.step(20.0)
    assert len(added) == 3                               # explicit: one pass a step
    np.testing.assert_array_equal(added[0], np.zeros(N))
    np.testing.assert_allclose(added[1], 0.3, rtol=1e-12)
    np.testing.assert_allclose(added[2], 0.3, rtol=1e-12)


def test_after_step_is_called_with_every_accepted_record():
    calls = []
    aero, structure = make_participants()
    coupling = Coupling(aero, structure, N, CouplingSettings())
    coupling.start()
    loop = CoupledRun(coupling, h0=H, after_step=calls.append)
    loop.run_until(4 * H, lambda t: 20.0)
    assert calls == loop.take_records() and len(calls) == 4


def test_set_scales_sets_the_default_floors_and_keeps_explicit_ones():
    aero, structure = make_participants()
    coupling = Coupling(aero, structure, N, CouplingSettings(tol=1e-4))
    coupling.set_scales((2e-3, 0.25, 300.0))
    assert coupling.floors == pytest.approx((2e-7, 2.5e-5, 3e-2), rel=1e-15)
    fixed = Coupling(aero, structure, N, CouplingSettings(tol=1e-4, floors=(1.0, 2.0, 3.0)))
    fixed.set_scales((2e-3, 0.25, 300.0))
    assert fixed.floors == (1.0, 2.0, 3.0)


def test_the_grid_grows_back_after_the_settings_successes():
    settings = CouplingSettings(grow_after=3, max_halvings=2)
    run = CoupledRun(Coupling(*make_participants(), N, settings), h0=H)
    assert run.grid.grow_after == 3
    grid = TimeGrid(0.0, 1.0, 2, grow_after=3)
    grid.halve()
    steps = []
    for _ in range(6):
        steps.append(grid.h)
        grid.advance()
    assert steps == [0.5, 0.5, 0.5, 0.5, 1.0, 1.0]        # 3 successes, then on a multiple
    grid.set_position(grid.position())
    with pytest.raises(CouplingError, match="time grid position"):
        grid.set_position([0, 3, 0])


def test_settings_recorded_under_old_names_still_load():
    recorded = {"method": "aitken", "tol": 1e-4, "max_iterations": 12, "floors": [1, 2, 3]}
    settings = CouplingSettings.from_dict(recorded)
    assert settings.max_subiterations == 12 and settings.floors == (1, 2, 3)
    assert CouplingSettings.from_dict({"max_subiterations": 7}).max_subiterations == 7
    with pytest.raises(CouplingError, match=r"tol = 2.0: must be a number in \(0, 1\)"):
        CouplingSettings(tol=2.0)
