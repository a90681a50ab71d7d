"""Convergence stopping for ensembles (`granseg run ... --replicas N --until-error QUANTITY=X`): extend every
replica until the largest between-replica error of one profile falls below X, so a run stops when its error bars
are small enough rather than after a fixed duration.

Each round: the ensemble's profiles (granseg.analysis.ensemble.ensemble_profiles, default averaging window: the
second half of the runs); done when the replica steadiness check passes (first vs second half of the window in
units of the replica errors, rms z < 2 for every quantity) and max over species A, B and slices of the replica
error of QUANTITY <= X. Otherwise every replica is extended (granseg.runner.extend, as Dask tasks) to a longer
t-dagger predicted from error ~ 1 / sqrt(averaging time) (at least x1.25), capped at the time limit; at the limit
the loop stops and says the target was not reached. Every round is logged in the ensemble record's history.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import GransegError

__all__ = ["Convergence", "parse_until_error", "until_error", "MIN_REPLICAS", "MIN_GROWTH"]

MIN_REPLICAS = 4     # fewer replicas give an error estimate itself uncertain by > 40 %
MIN_GROWTH = 1.25    # each extension lengthens the runs by at least this factor (one round is costly to analyse)
DEFAULT_LIMIT = 4.0  # without max_t_dagger: at most this many times the ensemble's duration


@dataclass
class Convergence:
    """Outcome of until_error: converged (target reached and steady), reason (one line for the user), t_dagger
    (t U / Y the replicas reached), max_error (largest replica error of the quantity, its own units), rounds
    (one dict per round: t_dagger, max_error, steady, drifting, action)."""
    converged: bool
    reason: str
    t_dagger: float
    max_error: float
    rounds: list = field(default_factory=list)


def _error_quantities():
    from .analysis.profiles import QUANTITIES
    return tuple(q for q in QUANTITIES if q != "n")


def parse_until_error(text):
    """'QUANTITY=X' -> (quantity, X): quantity a column of the profiles table (phi, nu, u_over_U, sqrtT_over_U,
    ...), X > 0 in that quantity's own units. Raises GransegError naming --until-error and the fix."""
    qs = _error_quantities()
    if not isinstance(text, str) or "=" not in text:
        raise GransegError(f"--until-error {text!r}: expected QUANTITY=X; fix: e.g. --until-error phi=0.05")
    q, _, x = (s.strip() for s in text.partition("="))
    if q not in qs:
        raise GransegError(f"--until-error {text}: unknown quantity {q!r}; fix: use one of {', '.join(qs)} "
                           "(e.g. --until-error phi=0.05)")
    try:
        target = float(x)
    except ValueError:
        raise GransegError(f"--until-error {text}: {x!r} is not a number; fix: give the error to reach in the "
                           f"units of {q}, e.g. --until-error {q}=0.05") from None
    if not math.isfinite(target) or target <= 0:
        raise GransegError(f"--until-error {text}: the target error must be a positive number; fix: e.g. "
                           f"--until-error {q}=0.05")
    return q, target


def _max_error(table, quantity):
    sel = table.species.isin(["A", "B"])
    se = table.loc[sel, f"{quantity}_se"].to_numpy(dtype=float)
    se = se[np.isfinite(se)]
    return float(se.max()) if se.size else float("nan")


def _reached(ens):
    """Shortest t-dagger the complete replicas reached (their last frame)."""
    ts = ens.case.time_scale
    return min(float(rd.times[-1]) / ts for rd in ens.replicas(complete_only=True))


def until_error(ensemble, quantity, target, max_t_dagger=None, execution=None, progress=True, n_slices=20,
                n_blocks=10):
    """Extend the replicas of `ensemble` (Ensemble or its path; every replica finished) until the largest replica
    error of profile `quantity` over species A, B and slices is <= `target` and the ensemble is steady, or the
    replicas reached `max_t_dagger` (t U / Y; default 4x their present duration). Needs >= 4 replicas and an engine
    that can extend a run (reference, liggghts). Returns a Convergence. Raises GransegError before extending
    anything when the input cannot work."""
    from .analysis.ensemble import ensemble_profiles
    from .engines import get_engine
    from .ensemble import Ensemble
    from .execution import RunTask, run_tasks
    ens = ensemble if isinstance(ensemble, Ensemble) else Ensemble.open(ensemble)
    if quantity not in _error_quantities():
        raise GransegError(f"--until-error {quantity}: unknown quantity; fix: use one of "
                           f"{', '.join(_error_quantities())}")
    if not (math.isfinite(float(target)) and float(target) > 0):
        raise GransegError(f"--until-error {quantity}={target}: the target must be positive; fix: e.g. "
                           f"--until-error {quantity}=0.05")
    if ens.n_replicas < MIN_REPLICAS:
        raise GransegError(f"--until-error needs at least {MIN_REPLICAS} replicas (the ensemble has "
                           f"{ens.n_replicas}); fix: use --replicas {MIN_REPLICAS} or more")
    if not ens.is_complete:
        raise GransegError(f"{ens.path}: the ensemble is {ens.describe_status()}; --until-error extends finished "
                           "replicas only -- fix: run the same command again to finish the others first")
    rds = ens.replicas()
    eng = get_engine(ens.record["engine"])
    if not eng.can_extend(rds[0]):
        raise GransegError(f"--until-error: engine '{eng.name}' cannot continue a run, so the replicas cannot be "
                           "extended; fix: use an engine that can (reference, liggghts), or drop --until-error and "
                           "give --duration")
    t_now = _reached(ens)
    limit = float(max_t_dagger) if max_t_dagger is not None else DEFAULT_LIMIT * t_now
    if not (math.isfinite(limit) and limit > 0):
        raise GransegError(f"--max-duration {max_t_dagger!r} must be a positive t-dagger; fix: e.g. "
                           f"--max-duration {4 * t_now:g}")
    rounds = []
    while True:
        res = ensemble_profiles(ens.path, n_slices=n_slices, n_blocks=n_blocks)
        err = _max_error(res.table, quantity)
        st = res.steadiness
        drifting = [f"{r.quantity}[{r.species}]" for r in st.itertuples() if not r.steady] if len(st) else []
        steady = not drifting
        rnd = {"t_dagger": t_now, "max_error": err, "target": float(target), "quantity": quantity,
               "steady": steady, "drifting": drifting}
        if steady and np.isfinite(err) and err <= target:
            rnd["action"] = "converged"
            rounds.append(rnd)
            ens.log(event="until-error", **rnd)
            return Convergence(True, f"{quantity}: largest replica error {err:.3g} <= {target:g} and steady at "
                               f"t-dagger {t_now:.4g}", t_now, err, rounds)
        if t_now >= limit * (1 - 1e-9):
            rnd["action"] = "time limit"
            rounds.append(rnd)
            ens.log(event="until-error", **rnd)
            why = (f"largest replica error {err:.3g} > {target:g}" if not (np.isfinite(err) and err <= target)
                   else f"error {err:.3g} reached but still drifting in {', '.join(drifting)}")
            if not steady and not (np.isfinite(err) and err <= target):
                why += f", still drifting in {', '.join(drifting)}"
            return Convergence(False, f"time limit t-dagger {limit:.4g} reached before {quantity} converged: {why}",
                               t_now, err, rounds)
        # error ~ 1/sqrt(averaging time); the default window is the second half, so averaging time ~ t
        grow = (err / target) ** 2 if np.isfinite(err) and err > target else MIN_GROWTH
        t_next = min(limit, t_now * max(MIN_GROWTH, grow))
        rnd["action"] = f"extend to {t_next:.4g}"
        rounds.append(rnd)
        ens.log(event="until-error", **rnd)
        if progress:
            import sys
            print(f"granseg: until-error: t-dagger {t_now:.4g}: {quantity} error {err:.3g} (target {target:g})"
                  + (f", drifting in {', '.join(drifting)}" if drifting else ", steady")
                  + f"; extending the replicas to {t_next:.4g}", file=sys.stderr, flush=True)
        tasks = [RunTask(out=str(p), case=ens.case.to_dict(), engine=ens.record["engine"],
                         scene_kind=ens.record.get("scene_kind", "window"), extend_to=t_next,
                         label=f"{ens.path.name}/{p.name}") for p in ens.replica_paths]
        outcomes = run_tasks(tasks, execution, progress=progress, desc=f"{ens.path.name}: extend to {t_next:.4g}")
        failed = [o for o in outcomes if not o.ok]
        if failed:
            msg = failed[0].message.splitlines()[0] if failed[0].message else failed[0].status
            ens.log(event="until-error", t_dagger=t_next, action="extension failed",
                    failed=[o.label for o in failed])
            return Convergence(False, f"{len(failed)} replica extension(s) failed ({failed[0].label}: {msg}); "
                               "stopped", t_now, err, rounds)
        t_now = _reached(ens)
