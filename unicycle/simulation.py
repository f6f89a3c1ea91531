"""Closed-loop simulation of one unicycle: `simulate(controller, ...) -> Trajectory`.

The controller's torques are evaluated at the start of each step of length `dt` and
held over it (zero-order hold); `substeps` Runge-Kutta-Gill steps integrate it. The
C controllers (`Pattern1`, `Pattern2`, `Linear`) run entirely in C (`_core.rollout`,
csrc/rollout.c, GIL released); any other callable ``(t, q, qd) -> u`` is called from a
Python loop whose every step is the same C env step (`_core.rollout` of one step with the
torques given). A run stops when |gamma| or |beta| passes `tilt_limit` (status 'fell'):
nothing is integrated towards the coordinate singularity at |gamma| = pi/2. Statuses are
the names of the core's status table (`unicycle.batch.STATUS`).
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np

from . import _core
from .batch import STATUS
from .control import Callback, _CController
from .model import ACTUATORS, LOOP_TOLERANCE, NQ, Model, actuation_code, loop_gap
from .params import Params
from .trajectory import Trajectory

#: the paper's initial state (section 5): alpha = beta = gamma = 0.01 rad, at rest
PAPER_TILT = 0.01
#: runs of at least this many steps show a progress bar when `progress` is None
PROGRESS_STEPS = 50_000


def paper_initial_state(model: Model, tilt: float = PAPER_TILT):
    """(q0, qd0): alpha = beta = gamma = `tilt`, psi = eta = 0, knees assembled, at rest."""
    return model.assemble(alpha=tilt, beta=tilt, gamma=tilt), np.zeros(NQ)


def _has_module(name):
    try:
        return importlib.util.find_spec(name) is not None
    except ValueError:  # sys.modules[name] is None: blocked
        return False


def _progress_bar(total, progress, steps):
    if progress is False or (progress is None and steps < PROGRESS_STEPS):
        return None
    try:
        # tqdm.auto picks the notebook bar in Jupyter, which needs ipywidgets and otherwise
        # warns "IProgress not found": without ipywidgets take the text bar, silently
        if _has_module("ipywidgets"):
            from tqdm.auto import tqdm
        else:
            from tqdm.std import tqdm
    except ImportError:
        if progress:
            raise ImportError("progress=True needs tqdm (pip install tqdm)") from None
        return None
    return tqdm(total=total, unit="step", desc="simulate", leave=False)


#: the step and fall limit of controllers that do not state their own
DEFAULT_DT, DEFAULT_TILT_LIMIT = 1e-3, 1.0


def simulate(controller, t_final: float = 10.0, dt: float | None = None, q0=None, qd0=None,
             params: Params | None = None, substeps: int = 1, progress: bool | None = None,
             tilt_limit: float | None = None, actuation: str | None = None,
             label: str | None = None) -> Trajectory:
    """Runs `controller` from (q0, qd0) for `t_final` seconds.

    dt: the control step (s). A controller with a `dt` attribute (`unicycle.MPC`: the step
        its plans are made for) sets it: None takes it, another value raises ValueError.
        Otherwise the default is 1 ms.

    controller: a `unicycle.control` controller, or any callable ``(t, q, qd) -> u``
        (its ``actuation`` attribute, or the `actuation` argument, names the motors u
        drives; default 'all'). None applies no torque.
    q0, qd0: initial state (default: the paper's, `paper_initial_state`); projected
        onto the constraints first.
    progress: a tqdm bar; None shows one for runs of `PROGRESS_STEPS` steps or more.
    tilt_limit: |gamma| or |beta| (rad) beyond which the run stops as a fall; None takes
        the controller's `tilt_limit` attribute (`MPC`: 0.5, the envs' fall limit), else 1.

    When a Python controller raises, the exception propagates with the run up to that
    step attached as ``exc.trajectory`` (status 'controller_error'): in Jupyter,
    ``sys.last_value.trajectory.plot()`` shows what led there.
    """
    params = params or Params()
    model = Model(params)
    own_dt = getattr(controller, "dt", None) if not isinstance(controller, type) else None
    if isinstance(own_dt, (int, float)) and not isinstance(own_dt, bool):
        if dt is None:
            dt = float(own_dt)
        elif not (isinstance(dt, (int, float)) and abs(dt - own_dt) <= 1e-12 * own_dt):
            raise ValueError(f"dt: the controller plans with dt = {own_dt:g} s, got dt = {dt!r}; "
                             f"leave dt out (simulate takes the controller's)")
    elif dt is None:
        dt = DEFAULT_DT
    if tilt_limit is None:
        own = getattr(controller, "tilt_limit", None) if not isinstance(controller, type) else None
        tilt_limit = (float(own) if isinstance(own, (int, float)) and not isinstance(own, bool)
                      else DEFAULT_TILT_LIMIT)
    if not (isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final >= 0):
        raise ValueError(f"t_final: expected a finite time >= 0, got {t_final!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a finite time step > 0, got {dt!r}")
    if not (isinstance(tilt_limit, (int, float)) and 0 < tilt_limit < math.pi / 2):
        raise ValueError(f"tilt_limit: expected 0 < tilt_limit < pi/2 rad, got {tilt_limit!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
        raise TypeError(f"substeps: expected an int, got {type(substeps).__name__}")
    if not 1 <= substeps <= 1_000_000:
        raise ValueError(f"substeps: expected 1 <= substeps <= 1000000, got {substeps}")
    own_label = getattr(controller, "label", None) if not isinstance(controller, type) else None
    label = label or (own_label if isinstance(own_label, str) else None)
    reference = (controller if controller is not None and not isinstance(controller, type)
                 and isinstance(getattr(type(controller), "reference", None), property)
                 else None)
    if controller is None:
        controller = Callback(lambda t, q, qd: np.zeros(4), "pattern2")
    elif not isinstance(controller, _CController):
        _check_controller(controller)
        act = actuation or getattr(controller, "actuation", "all")
        if not isinstance(controller, Callback):
            controller = Callback(controller, act)
    steps = round(t_final / dt)
    if q0 is None:
        q0, qd_paper = paper_initial_state(model)
        qd0 = qd_paper if qd0 is None else qd0
    elif qd0 is None:
        qd0 = np.zeros(NQ)
    _check_closed(model, q0)
    q0, qd0 = model.project(q0, qd0)
    if isinstance(controller, _CController):
        parts, status = _run_c(model, controller, q0, qd0, dt, steps, substeps, tilt_limit,
                               progress)
    else:
        commands = [] if reference is not None else None
        try:
            parts, status = _run_python(model, controller, q0, qd0, dt, steps, substeps,
                                        tilt_limit, progress, reference, commands)
        except (Exception, KeyboardInterrupt) as e:
            parts = getattr(e, "_unicycle_partial", None)
            if parts is None:
                raise
            del e._unicycle_partial
            e.trajectory = _trajectory(parts, "controller_error", controller, steps, dt,
                                       tilt_limit, label, params, commands)
            e.add_note(f"simulate: the run up to t = {e.trajectory.t[-1]:g} s is in this "
                       f"exception's .trajectory (sys.last_value.trajectory in Jupyter)")
            raise
        return _trajectory(parts, status, controller, steps, dt, tilt_limit, label, params,
                           commands)
    return _trajectory(parts, status, controller, steps, dt, tilt_limit, label, params)


def _trajectory(parts, status, controller, steps, dt, tilt_limit, label, params, commands=None):
    t, x, u, res, energy = parts
    command = None
    if commands is not None:
        command = np.array(commands[:len(u)], dtype=np.float64).reshape(-1, 2)
    return Trajectory(t=t, q=x[:, :NQ].copy(), qd=x[:, NQ:].copy(), u=u, residual=res,
                      energy=energy, actuation=controller.actuation, status=status,
                      t_final=steps * dt, tilt_limit=tilt_limit,
                      label=label or getattr(controller, "kind", "callable"), params=params,
                      command=command)


def _check_closed(model, q0):
    gap = loop_gap(model, q0)
    if gap > LOOP_TOLERANCE:
        raise ValueError(f"q0: its leg loops are open by {gap:.3g} m (max |c1..c4|), more than "
                         f"unicycle.model.LOOP_TOLERANCE = {LOOP_TOLERANCE:g} m; projecting it "
                         f"would move the legs far. Build it with Model().assemble(psi=..., "
                         f"beta=..., alpha=..., gamma=...)")


def _check_controller(controller):
    """A clear error for what is not a controller (before `Callback` sees it)."""
    if isinstance(controller, type):
        raise TypeError(f"controller: got the class {controller.__name__}, expected an instance: "
                        f"simulate({controller.__name__}(), ...)")
    if isinstance(controller, tuple) and controller and isinstance(controller[0], _CController):
        raise TypeError("controller: got a tuple whose first item is a controller (as "
                        "linearize.lqr_controller() returns (controller, model, K)): pass "
                        "lqr_controller()[0]")
    if not callable(controller):
        raise TypeError(f"controller: expected Pattern1(), Pattern2(), Linear(...), None or a "
                        f"callable (t, q, qd) -> u, got {controller!r}")


#: the C rollout runs in calls of at most this many steps (about 20 ms each at one substep):
#: Ctrl-C is seen between calls (a chunked run equals one call, bit for bit)
ROLLOUT_CHUNK = 4096


def _run_c(model, controller, q0, qd0, dt, steps, substeps, tilt_limit, progress):
    p = model.params.to_array()
    bar = _progress_bar(steps, progress, steps)
    chunk = steps if bar is None else max(1000, steps // 100)
    chunk = max(1, min(chunk, ROLLOUT_CHUNK // substeps))
    pieces, k, q, qd, status = [], 0, q0, qd0, 0
    while True:
        n = min(chunk, steps - k)
        (t, x, u, res, energy), status, m = _core.rollout(
            p, controller.actuation_code, controller, q, qd, dt, n, substeps, k, tilt_limit, None)
        first = 0 if not pieces else 1  # each chunk repeats its start state
        pieces.append((t[first:m + 1], x[first:m + 1], u[:m], res[first:m + 1],
                       energy[first:m + 1]))
        k += m
        if bar is not None:
            bar.update(m)
        if status != 0 or k >= steps:
            break
        q, qd = x[m, :NQ], x[m, NQ:]
    if bar is not None:
        bar.close()
    return tuple(np.concatenate(a) for a in zip(*pieces)), STATUS.get(status, str(status))


def _record(model, q, qd):
    """(max |c|, max |A qd|) and the energy of a state, as NumPy computes them: the Python
    loop has recorded its residuals this way since before the C rollout, whose summation
    order differs in the last bits."""
    c, v = model.residuals(q, qd)
    return (np.max(np.abs(c)), np.max(np.abs(v))), model.energy(q, qd)


def _run_python(model, controller, q, qd, dt, steps, substeps, tilt_limit, progress,
                reference=None, commands=None):
    nu = len(ACTUATORS[controller.actuation])
    code = actuation_code(controller.actuation)
    p = model.params.to_array()
    t = np.zeros(steps + 1)
    x = np.zeros((steps + 1, 2 * NQ))
    u = np.zeros((steps, nu))
    res = np.zeros((steps + 1, 2))
    energy = np.zeros(steps + 1)
    x[0] = np.concatenate([q, qd])
    res[0], energy[0] = _record(model, q, qd)
    bar = _progress_bar(steps, progress, steps)
    status, k = "ok", 0
    try:
        for k in range(steps):
            tk = k * dt
            try:
                uk = np.asarray(controller(tk, q.copy(), qd.copy()), dtype=np.float64)
            except (Exception, KeyboardInterrupt) as e:
                # the run so far (states to t_k, torques of the steps taken)
                e._unicycle_partial = (t[:k + 1], x[:k + 1], u[:k], res[:k + 1],
                                       energy[:k + 1])
                raise
            if reference is not None:
                commands.append(reference.reference)
            if uk.shape != (nu,):
                raise ValueError(f"controller returned shape {uk.shape}; actuation "
                                 f"{controller.actuation!r} expects ({nu},)")
            u[k] = uk
            # the one env step (csrc/step.c): actuation, RKG, projection, fall test
            (_, xk, _, _, _), st, taken = _core.rollout(p, code, None, q, qd, dt, 1, substeps, k,
                                                         tilt_limit, u[k:k + 1])
            if taken == 0:  # failed: the step recorded nothing
                status = STATUS.get(st, str(st))
                break
            q, qd = xk[1, :NQ], xk[1, NQ:]
            t[k + 1] = tk + dt
            x[k + 1] = xk[1]
            res[k + 1], energy[k + 1] = _record(model, q, qd)
            if bar is not None:
                bar.update(1)
            if st != 0:
                status = STATUS[st]
                k += 1
                break
        else:
            k = steps
    finally:
        if bar is not None:
            bar.close()
    return (t[:k + 1], x[:k + 1], u[:k], res[:k + 1], energy[:k + 1]), status
