"""The shell's time integration: one step of Newmark / generalized alpha with Newton.

- :func:`step` one time step of a :class:`ShellModel <fmus.shell_structure.model.ShellModel>`
  from a :class:`ShellState`, a pure function of (state, pressure, dt, tol, guess), by
  one of three rules (:func:`integrator_coefficients`): Newmark's constant average
  acceleration (``rho_infinity = 1``, ``amplitude_decay = 0``), the generalized-alpha
  method with numerical damping of the high frequencies (``rho_infinity < 1``), or
  Newmark's method with an amplitude decay factor (``amplitude_decay > 0``, the form of
  ANSYS's ``TINTP``: delta = 1/2 + gamma, alpha = (1 + gamma)^2 / 4);
- its Newton loop (:func:`_newmark_step`): the predictor, modified Newton with the
  iteration matrix of :func:`iteration_matrix` reused while the residual contracts, and
  Anderson mixing of the corrections (:class:`_AndersonMixing`);
- the warm start from an earlier attempt of the same step (:func:`check_guess`).

The functions take the model as their first argument and use its residual pieces
(internal and pressure forces, tangent matrix, correction norms, the factor cache):
the model is the discretisation, this module how it is advanced in time.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from .errors import ConvergenceError, ShellInputError
from .rotations import relative_rotation_vector, rotate, rotation_matrix, rotation_vector
from .state import ShellState, StepInfo, pseudo_acceleration

log = logging.getLogger(__name__)


def generalized_alpha(rho_infinity: float) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of the generalized-alpha method for
    ``rho_infinity`` (Chung & Hulbert, J. Appl. Mech. 60, 1993): second-order accurate,
    with spectral radius rho_infinity at infinite frequency. rho_infinity = 1 is
    Newmark's average acceleration (alpha_m = alpha_f = 1/2, beta = 1/4, gamma = 1/2).
    """
    r = rho_infinity
    alpha_m, alpha_f = (2.0 * r - 1.0) / (r + 1.0), r / (r + 1.0)
    gamma = 0.5 + alpha_f - alpha_m
    return alpha_m, alpha_f, 0.25 * (gamma + 0.5) ** 2, gamma


def amplitude_decay_newmark(decay: float) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of Newmark's method with the amplitude decay factor
    ``decay`` (ANSYS Mechanical APDL's ``TINTP`` GAMMA, default 0.005 there): Newmark's
    gamma = 1/2 + decay and beta = (1 + decay)^2 / 4, equilibrium at the step's end
    (alpha_m = alpha_f = 0). First-order accurate for decay > 0; decay = 0 is the average
    acceleration."""
    return 0.0, 0.0, 0.25 * (1.0 + decay) ** 2, 0.5 + decay


def integrator_coefficients(rho_infinity: float = 1.0, amplitude_decay: float = 0.0
                            ) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of the integrator that ``rho_infinity`` and
    ``amplitude_decay`` select: the generalized alpha for rho_infinity < 1, the decaying
    Newmark for amplitude_decay > 0, the average acceleration for (1, 0). Both at once are
    refused."""
    if rho_infinity != 1.0 and amplitude_decay != 0.0:
        raise ShellInputError(f"rho_infinity = {rho_infinity!r} and amplitude_decay = "
                              f"{amplitude_decay!r}: choose one integrator (rho_infinity < 1 "
                              f"for the generalized alpha, amplitude_decay > 0 for Newmark "
                              f"with amplitude decay; the other at its neutral value, 1 or "
                              f"0)")
    if amplitude_decay != 0.0:
        return amplitude_decay_newmark(amplitude_decay)
    return generalized_alpha(rho_infinity)


def is_average_acceleration(coefficients: tuple[float, float, float, float]) -> bool:
    """Whether ``coefficients`` are Newmark's average acceleration (the rule stepped in
    its own, older form, bitwise as before the other two)."""
    return tuple(coefficients) == (0.5, 0.5, 0.25, 0.5)


def newmark_coefficients(coefficients: tuple[float, float, float, float], dt: float
                         ) -> tuple[float, float]:
    """(d a/d u, d v/d u) of the step's end state for the integrator ``coefficients``
    (:func:`integrator_coefficients`): the mass and damping coefficients of the
    iteration matrix; (4/dt^2, 2/dt) for the average acceleration."""
    if is_average_acceleration(coefficients):
        return 4.0 / dt**2, 2.0 / dt
    alpha_m, alpha_f, beta_n, gamma = coefficients
    return (1.0 - alpha_m) / ((1.0 - alpha_f) * beta_n * dt**2), gamma / (beta_n * dt)


def iteration_matrix(model, u, v, p, dt):
    """LU of K_t + c_v C + c_a M of ``model`` at (u, v, p), c_a and c_v of
    :func:`newmark_coefficients`; cached in the model's factor cache by the exact
    arguments."""
    def matrix():
        mass_coef, damping_coef = newmark_coefficients(model.integrator, dt)
        return model.tangent_matrix(u, v, p, mass_coef=mass_coef, damping_coef=damping_coef)

    key = (u.tobytes(), v.tobytes(), p.tobytes(), float(dt))
    # single precision where Newton iterates anyway: the nonlinear theories
    return model._factor_cache.factor(key, matrix, single=model.theory != "linear")


class _AndersonMixing:
    """Anderson acceleration of the modified Newton iteration (Walker & Ni 2011, SINUM 49).

    With a stale iteration matrix K_s the correction g = -K_s^{-1} r is a fixed-point map
    whose contraction is poor where the tangent has changed since K_s was formed (at large
    amplitude the membrane-bending coupling turns with the slope). Anderson mixing applies
    the combination of the last corrections that minimises the weighted norm of g; on a
    linear map that is GMRES preconditioned by K_s, for a few vector operations per
    iteration. Convergence is still judged on the true residual.

    weights (n_free,) scale the dofs in the least-squares norm (rotations against
    translations); depth is the number of correction differences kept.
    """

    def __init__(self, weights: np.ndarray, depth: int = 5):
        self.weights, self.depth = weights, depth
        # ring buffers of the last differences; their order does not matter to the fit
        self._dg = np.empty((depth, len(weights)))
        self._dx = np.empty((depth, len(weights)))
        self.reset()

    def reset(self) -> None:
        """Forget the history (the fixed-point map changes with a new matrix)."""
        self.mixed = 0              # number of correction differences the last step combined
        self._next = 0
        self._g = None
        self._step = None

    def step(self, g: np.ndarray) -> np.ndarray:
        """Modified-Newton correction g (n_free,) at the current iterate -> the correction
        to apply (g itself on the first call after a reset)."""
        step = g
        if self._g is not None:
            np.subtract(g, self._g, out=self._dg[self._next])
            self._dx[self._next] = self._step
            self._next = (self._next + 1) % self.depth
            self.mixed = min(self.mixed + 1, self.depth)
            dg, dx = self._dg[:self.mixed], self._dx[:self.mixed]
            wdg = dg * self.weights
            # least squares min |w (g - dg^T gamma)| through its small normal equations
            gram = wdg @ wdg.T
            gamma = np.linalg.lstsq(gram, wdg @ (self.weights * g), rcond=1e-12)[0]
            step = g - gamma @ (dx + dg)
        self._g, self._step = g, step
        return step


def step(model, state: ShellState, pressure, dt: float, tol: float = 1e-6,
         max_iterations: int = 25, guess: ShellState | None = None):
    """:meth:`ShellModel.step <fmus.shell_structure.model.ShellModel.step>` of ``model``
    (its docstring is the contract): the checks of dt and the pressure, the warm start
    from ``guess`` and, where Newton fails from it, the cold step."""
    if not (np.isfinite(dt) and dt > 0):
        raise ShellInputError(f"dt = {dt!r}: must be finite and > 0")
    p = model._check_pressure(pressure)
    if guess is None:
        return _newmark_step(model, state, p, dt, tol, max_iterations, None)
    check_guess(model, guess, state, dt)
    try:
        return _newmark_step(model, state, p, dt, tol, max_iterations, guess)
    except ConvergenceError as err:
        log.info("step at t = %.6g s: warm start failed (%s); solving from the predictor",
                 state.t, err)
        failed_iterations = err.iterations or 0
    new_state, info = _newmark_step(model, state, p, dt, tol, max_iterations, None)
    return new_state, replace(info,
                              newton_iterations=info.newton_iterations + failed_iterations)


def _newmark_step(model, state: ShellState, p: np.ndarray, dt: float, tol: float,
                  max_iterations: int, guess: ShellState | None):
    """:func:`step` with checked inputs; p (n_nodes,) Pa."""
    asm = model.assembler
    free = asm.free_ids
    u_n, v_n, a_n = state.u, state.v, state.a
    if model.theory == "corotational":
        R_n = rotation_matrix(u_n[:, 3:])
    c_a = 4.0 / dt**2
    coefficients = model.integrator
    average = is_average_acceleration(coefficients)
    if not average:
        # generalized alpha in the form of Arnold & Bruls (Multibody Syst. Dyn. 18, 2007),
        # valid on the rotation group: equilibrium at the step's end, the update
        # through the pseudo-acceleration a_hat,
        #   delta = dt v_n + dt^2 ((1/2 - beta) a_hat_n + beta a_hat),
        #   v = v_n + dt ((1 - gamma) a_hat_n + gamma a_hat),
        #   (1 - alpha_m) a_hat + alpha_m a_hat_n = (1 - alpha_f) a + alpha_f a_n;
        # the decaying Newmark is its case alpha_m = alpha_f = 0 (a_hat = a)
        alpha_m, alpha_f, beta_n, gamma = coefficients
        ah_n = pseudo_acceleration(state)
        ah_known = dt * v_n + (0.5 - beta_n) * dt**2 * ah_n
        v_known = v_n + (1.0 - gamma) * dt * ah_n

    corotational = model.theory == "corotational"

    def end_state(delta):
        """(a, v, u, a_hat) at the step's end for the increment delta (the
        integrator's update; u's rotation vectors are left at u_n's for the
        corotational theory, which carries the rotations in R; a_hat None for the
        average acceleration)."""
        a_hat = None
        if average:
            a = c_a * (delta - dt * v_n) - a_n
            v = v_n + 0.5 * dt * (a_n + a)
        else:
            a_hat = (delta - ah_known) / (beta_n * dt**2)
            a = ((1.0 - alpha_m) * a_hat + alpha_m * ah_n - alpha_f * a_n) / (1.0 - alpha_f)
            v = v_known + gamma * dt * a_hat
        if corotational:
            u = np.concatenate([u_n[:, :3] + delta[:, :3], u_n[:, 3:]], axis=1)
        else:
            u = u_n + delta
        return a, v, u, a_hat

    def residual(a, v, u, R):
        """(free-dof residual, its norm relative to max(|load|, |inertia|, floor))."""
        if corotational:
            f_int, _, _ = model.internal_forces(u, v, R=R)
        else:
            f_int, _, _ = model.internal_forces(u, v)
        f_p, _ = model.pressure_forces(u, p)
        inertia = model.mass * a.ravel()
        r = (inertia + f_int - f_p)[free]
        scale = max(np.abs(f_p[free]).max(), np.abs(inertia[free]).max(), model._force_scale())
        return r, np.abs(r).max() / scale

    first = None                    # the first iterate's residual, where already known
    if guess is None:
        # predictor: unchanged (pseudo-)acceleration
        delta = dt * v_n + 0.5 * dt**2 * (a_n if average else ah_n)
        delta.reshape(-1)[model.fixed] = 0.0
        if corotational:
            # rotations are updated multiplicatively, R <- exp(spin(d)) R, the
            # parametrisation of the tangent; delta[:, 3:] is then the rotation vector
            # of the step's incremental rotation R R_n^T
            R = rotate(delta[:, 3:], R_n)
        first = residual(*end_state(delta)[:3], R if corotational else None)
        if first[1] > 1.0:
            # the predictor's residual exceeds the load and inertia themselves: the
            # unchanged acceleration carries the undamped high-frequency content the
            # average acceleration keeps (membrane and drilling modes far above 1/dt,
            # in a large LCO). Also try the unchanged velocity and the unchanged
            # position, and start from the smallest residual of the three (on the
            # 16-element wing in its LCO at 28 m/s: 3e3, then about 1; the first
            # Newton pass's iterations 13.7 -> 7.2, refactorizations 3.7 -> 1.3, no
            # discarded steps instead of one in 18)
            for candidate in (dt * v_n, np.zeros_like(v_n)):
                candidate.reshape(-1)[model.fixed] = 0.0
                R_c = rotate(candidate[:, 3:], R_n) if corotational else None
                trial = residual(*end_state(candidate)[:3], R_c)
                if trial[1] < first[1]:
                    delta, R, first = candidate, R_c, trial
        if state.tangent_dt == dt:
            ref = (state.tangent_u, state.tangent_v, state.tangent_p)
        else:
            ref = (u_n, v_n, p)
    else:
        delta = guess.u - u_n
        if corotational:
            R = rotation_matrix(guess.u[:, 3:])
            delta[:, 3:] = relative_rotation_vector(R, R_n)
        delta.reshape(-1)[model.fixed] = 0.0
        ref = (guess.tangent_u, guess.tangent_v, guess.tangent_p)
    lu = iteration_matrix(model, *ref, dt)
    refactorizations = 0
    prev_norm = np.inf
    iterations = 0
    last_correction = last_newton_correction = None
    anderson = _AndersonMixing(model._correction_weights())
    while True:
        a, v, u, a_hat = end_state(delta)
        if (model._small_correction(last_correction, delta, tol)
                and model._small_correction(last_newton_correction, delta, tol)):
            # accepted whatever its residual, so that residual is not evaluated
            break
        if first is not None:
            (r, norm), first = first, None
        else:
            r, norm = residual(a, v, u, R if corotational else None)
        if not np.isfinite(norm):
            raise ConvergenceError(f"step at t = {state.t:.6g} s: residual is not finite",
                                   iterations=iterations)
        log.debug("t = %.6g s, Newton %d: relative residual %.3e", state.t, iterations, norm)
        if norm <= tol:
            break
        if iterations >= max_iterations:
            raise ConvergenceError(f"step at t = {state.t:.6g} s, dt = {dt:.3g} s: Newton did "
                                   f"not converge in {iterations} iterations (relative "
                                   f"residual {norm:.3g} > {tol:.3g})", iterations=iterations)
        # a stale matrix is kept while the residual contracts by 0.3 per iteration, or
        # worse only until Anderson mixing has three corrections to combine: one slow
        # iteration is typical after the first correction, and mixing mends it at a
        # fraction of the cost of a new matrix
        if iterations > 0 and (norm > prev_norm or (norm > 0.3 * prev_norm
                                                    and anderson.mixed >= 2)):
            u_here = u.copy()
            if corotational:
                u_here[:, 3:] = rotation_vector(R)
            ref = (u_here, v, p)
            lu = iteration_matrix(model, u_here, v, p, dt)
            refactorizations += 1
            anderson.reset()
        newton_correction = lu.solve(-r)
        # the displacement criterion asks both the applied (mixed) correction and the
        # plain modified-Newton one to be negligible
        last_newton_correction = np.zeros(model.n_dof)
        last_newton_correction[free] = newton_correction
        last_newton_correction = last_newton_correction.reshape(model.n_nodes, 6)
        correction = np.zeros(model.n_dof)
        correction[free] = anderson.step(newton_correction)
        correction = correction.reshape(model.n_nodes, 6)
        last_correction = correction
        if corotational:
            delta[:, :3] += correction[:, :3]
            R = rotate(correction[:, 3:], R)
            delta[:, 3:] = relative_rotation_vector(R, R_n)
        else:
            delta = delta + correction
        prev_norm = norm
        iterations += 1
    if corotational:
        u[:, 3:] = rotation_vector(R)
    new_state = ShellState(state.t + dt, u, v, a, ref[0], ref[1], ref[2], float(dt),
                           None if average else a_hat)
    return new_state, StepInfo(iterations, True, float(norm), refactorizations)


def check_guess(model, guess, state: ShellState, dt: float) -> None:
    """Refuse a warm start that cannot be an earlier attempt of this step.

    Checked: the type, the shapes, finite values, the end time state.t + dt (bitwise,
    as a step computes it) and the iteration matrix's dt. Not checked (it would need the
    start state inside the guess): that the attempt started from this very state; a
    guess from another start state is still a valid first iterate, only a worse one.
    """
    if not isinstance(guess, ShellState):
        raise ShellInputError(f"guess is a {type(guess).__name__}: expected the "
                              f"ShellState an earlier attempt of this step returned")
    for name in ("u", "v", "a", "tangent_u", "tangent_v"):
        shape = np.shape(getattr(guess, name))
        if shape != (model.n_nodes, 6):
            raise ShellInputError(f"guess.{name} has shape {shape}: expected "
                                  f"({model.n_nodes}, 6)")
    if np.shape(guess.tangent_p) != (model.n_nodes,):
        raise ShellInputError(f"guess.tangent_p has shape {np.shape(guess.tangent_p)}: "
                              f"expected ({model.n_nodes},)")
    if guess.t != state.t + dt:
        raise ShellInputError(f"guess.t = {guess.t!r} s: a guess must end where this step "
                              f"ends, state.t + dt = {state.t + dt!r} s (an attempt of "
                              f"another step, or of another dt)")
    if guess.tangent_dt != dt:
        raise ShellInputError(f"guess.tangent_dt = {guess.tangent_dt!r} s: its iteration "
                              f"matrix must be for this step's dt = {dt!r} s")
    if not (np.all(np.isfinite(guess.u)) and np.all(np.isfinite(guess.tangent_u))
            and np.all(np.isfinite(guess.tangent_v))
            and np.all(np.isfinite(guess.tangent_p))):
        raise ShellInputError("guess holds NaN or infinity")
