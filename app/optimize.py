"""Score sampling, the grid search and refinement: the optimal base pose (paper §III-C, §V).

The answer first (:func:`answer_arm`, seconds, exact): an exact coarse grid of the arm's
range, refined exactly from its best local maxima; :mod:`app.pipeline` shows it before the
paper's surrogate pipeline (:func:`optimize_arm`), which keeps it unless it finds better.

For one arm: sample M base poses uniformly in the arm's range and score them exactly;
fit LASSO, SVR (RBF) and an MLP (:mod:`app.surrogates`) to score(X, Y, Θ) on inputs normalised
to [-1, 1]; take the
maximum of the best model on a grid³ of bases; score it exactly and refine it locally with
the exact scorer; and, because exact scoring is fast, also score exactly the grid bases that
can hold the optimum at any α (the whole grid when it is small: :func:`exact_candidates`), so
the user sees how far the surrogate was from the truth. Validation on held-out test
recordings compares the optimum with random placements (paper Table II).

Progress goes through ``progress(Progress(arm, stage, fraction))`` (:mod:`app.progress`);
``cancel()`` returning True stops the
work between chunks with :class:`app.errors.Cancelled`.
"""

from __future__ import annotations

import time

import numpy as np

from app import checks, maps, robust, scoring
from app import tolerance as tol
from app.arm_result import ArmResult
from app.base_pose import BasePose, ScoredBase
from app.errors import Cancelled
from app.grid import ANSWER_GRID, grid_bases, local_maxima, normalise, refine, uniform_bases
from app.pattern import WorkingPattern
from app.progress import DONE, Progress
from app.scorer import Scorer
from app.settings import BaseRange, Settings
from app.side_by_side import per_arm

GRID_CHUNK = 65_536  # bases per surrogate evaluation chunk
MLP_SUBPROCESS_WORK = 1_000_000  # epochs × samples from which side-by-side MLPs train in child processes
#: The stages of the exact answer (answer_arm): the first ones of STAGE_WEIGHTS.
ANSWER_STAGES = ("answer grid", "answer refinement", "tolerance", "robust optimum")
#: The stages :func:`optimize_arm` reports through ``progress``, in order, with their rough
#: share of its time at the default settings (bench/bench_optimize.py), so that a caller
#: can show one overall progress bar.
STAGE_WEIGHTS = {
    "answer grid": 0.6,
    "answer refinement": 1.0,
    "tolerance": 0.5,
    "robust optimum": 0.5,  # 1.2–1.5 s where a cart error is set, else not reported
    "sampling scores": 1.0,
    "fitting lasso": 0.2,
    "fitting svr": 4.5,
    "fitting mlp": 9.3,
    "surrogate grid search": 0.5,
    "exact grid": 10.0,
    "done": 0.0,
}


#: Up to this many grid bases, the exact grid is the whole grid.
EXACT_FULL_GRID = 65_536
#: Beyond it: for each of these α, the surrogate's best bases …
EXACT_ALPHAS = np.linspace(0.0, 1.0, 11)
EXACT_TOP = 4_096
#: … plus every k-th grid point along each axis, so that a surrogate wrong somewhere
#: cannot hide a region from the exact check.
EXACT_COARSE = 20


def exact_candidates(pred_parts: np.ndarray, grid: int, i_opt: int) -> np.ndarray:
    """Indices (sorted) of the grid bases that get an exact score.

    A small grid (≤ EXACT_FULL_GRID bases) is scored whole. On a larger one (80³ = 512,000
    by default) exact scores go to the bases the surrogate ranks in its EXACT_TOP at any of
    EXACT_ALPHAS (the score is linear in α, so these cover the optimum at every α), a
    coarse EXACT_COARSE³ sub-grid, and the surrogate optimum: ~20,000 bases, a tenth of the
    scoring, with the same optimum (bench/bench_optimize.py checks it against the whole grid).
    """
    n = len(pred_parts)
    if n <= EXACT_FULL_GRID:
        return np.arange(n)
    picks = [np.argpartition(-scoring.combine(pred_parts, a), EXACT_TOP)[:EXACT_TOP] for a in EXACT_ALPHAS]
    step = max(1, int(np.ceil(grid / EXACT_COARSE)))
    ax = np.arange(0, grid, step)
    ix, iy, it = np.meshgrid(ax, ax, ax, indexing="ij")
    picks.append(np.ravel_multi_index((ix.ravel(), iy.ravel(), it.ravel()), (grid,) * 3))
    picks.append(np.array([i_opt]))
    return np.unique(np.concatenate(picks))


#: The answer (:func:`answer_arm`): the exact score on an ANSWER_GRID³ grid of the range (app.grid) …
#: … then exact refinement of its best local maxima: ANSWER_STARTS at the settings' α, and
#: one at each of ANSWER_ALPHAS, so that the exact optimum at any α is at hand (grid_optimum).
ANSWER_STARTS = 4
ANSWER_ALPHAS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: The surrogate stage replaces the answer only with a base better by more than this (score;
#: results are reported to 0.1): the placement a user saw first does not move a millimetre for
#: nothing, nor does the pair search run again.
ANSWER_KEPT_WITHIN = 0.05


class _Recorded:
    """A Scorer at one α that keeps every base it scores, with both parts: the refinements'
    points become exact candidates for every α."""

    def __init__(self, score: Scorer, alpha: float, cancel=None):
        self.score, self.alpha, self.cancel = score, alpha, cancel
        self.bases: list[np.ndarray] = []
        self.parts: list[np.ndarray] = []

    def __call__(self, bases):
        parts = self.score.parts(bases, cancel=self.cancel)
        self.bases.append(np.asarray(bases))
        self.parts.append(parts)
        return scoring.combine(parts, self.alpha)


def answer_arm(arm: str, pattern: WorkingPattern, settings: Settings, progress=None, cancel=None) -> ArmResult:
    """The recommended base for one arm, exact and without the surrogates (about a second).

    The exact score on an ANSWER_GRID³ grid of the arm's range (both parts, so every α), then
    :func:`refine` from its ANSWER_STARTS best local maxima at the settings' α, and from the
    best one at each of ANSWER_ALPHAS; the refined best at the settings' α is the answer. Every
    base scored is kept as an exact candidate (``grid_optimum`` at any α). bench/bench_answer.py
    checks the answer against the whole exact grid³ of the settings.
    """
    if arm not in settings.ranges:
        raise ValueError(f"no base range for arm {arm!r}")
    if len(pattern.rep_positions) == 0:
        raise ValueError(f"{arm} arm: the working pattern has no representative poses")
    rng_ = settings.ranges[arm]
    score = Scorer(pattern, settings, arm)
    alpha = settings.alpha
    n = min(ANSWER_GRID, settings.grid)
    timings = {}

    def stage(name, fraction):
        if progress is not None:
            progress(Progress(arm, name, float(fraction)))

    t0 = time.perf_counter()
    grid = grid_bases(rng_, n)
    parts = score.parts(grid, progress=lambda f: stage("answer grid", f), cancel=cancel)
    total = scoring.combine(parts, alpha)
    timings["answer_grid"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    starts = [(i, alpha) for i in local_maxima(total, (n,) * 3, ANSWER_STARTS)]
    starts += [(local_maxima(scoring.combine(parts, a), (n,) * 3, 1)[0], a) for a in ANSWER_ALPHAS
               if not np.isclose(a, alpha)]
    best, best_score = grid[starts[0][0]], -np.inf
    recorders = []
    for k, (i, a) in enumerate(starts):
        stage("answer refinement", k / len(starts))
        rec = _Recorded(score, a, cancel)
        b, s = refine(rec, grid[i], rng_, n)
        recorders.append(rec)
        if np.isclose(a, alpha) and s > best_score:
            best, best_score = b, s
    stage("answer refinement", 1.0)
    timings["answer_refine"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    contour = maps.contour(score, None, rng_, best[2], settings.contour_resolution)
    timings["contour"] = time.perf_counter() - t0
    stage("tolerance", 0.0)
    t0 = time.perf_counter()
    tolerance = tol.tolerances(score, best, settings.tolerance_levels, reference=best_score)
    timings["tolerance"] = time.perf_counter() - t0
    stage("tolerance", 1.0)
    t0 = time.perf_counter()
    if settings.cart_error is not None:
        stage("robust optimum", 0.0)
    robust_result = robust_at(score, settings, rng_, best, grid, total)
    if robust_result is not None:
        stage("robust optimum", 1.0)
        timings["robust"] = time.perf_counter() - t0
    i_grid = int(np.argmax(total))
    result = ArmResult(
        arm=arm,
        optimum=None,
        refined=ScoredBase(BasePose.from_array(best), float(best_score), start=f"exact {n}³ grid"),
        grid_exact_best=ScoredBase(BasePose.from_array(grid[i_grid]), float(total[i_grid]), checked=int(len(grid))),
        regressors={},
        best_model=None,
        reachability=score.reachability(best),
        contour=contour,
        timings_s=timings,
        alpha=alpha,
        candidates=np.concatenate([grid] + [b for r in recorders for b in r.bases]),
        candidate_parts=np.concatenate([parts] + [p for r in recorders for p in r.parts]),
        tolerance=tolerance,
        robust=robust_result,
    )
    result.warnings = checks.result_warnings(arm, result, settings)
    return result


def robust_at(score, settings: Settings, rng_: BaseRange, nominal, grid=None, total=None):
    """app.robust.robust_optimum with the settings' cart error against the ``nominal`` base, from
    an exact ANSWER_GRID³ grid of the range (``grid`` and its scores ``total`` where at hand);
    None without a cart error."""
    error = settings.cart_error
    if error is None:
        return None
    n = min(ANSWER_GRID, settings.grid)
    if grid is None:
        grid = grid_bases(rng_, n)
        total = score(grid)
    return robust.robust_optimum(score, grid, total, (n,) * 3, rng_, error, nominal)


class _Stages:
    """One arm's optimisation in progress: its progress reports, cancel checks and stage timings [s]."""

    def __init__(self, arm: str, progress, cancel):
        self.arm, self.progress, self.cancel = arm, progress, cancel
        self.timings: dict = {}

    def report(self, name: str):
        """progress(fraction) for the stage ``name``."""
        def report(fraction):
            if self.progress is not None:
                self.progress(Progress(self.arm, name, float(fraction)))
        return report

    def check(self) -> None:
        if self.cancel is not None and self.cancel():
            raise Cancelled("optimisation cancelled")

    def timed(self, name: str, t0: float) -> None:
        self.timings[name] = time.perf_counter() - t0


def _dataset(run: _Stages, score: Scorer, rng_: BaseRange, rng, settings: Settings):
    """Dataset D (paper §III-C): settings.samples uniform bases with both parts of their exact
    score, so the surrogates serve every α: (X normalised (M, 3), Y parts (M, 2), y at α (M,),
    held-out indices, training indices)."""
    t0 = time.perf_counter()
    bases = uniform_bases(settings.samples, rng_, rng)
    Y = score.parts(bases, progress=run.report("sampling scores"), cancel=run.cancel)
    y = scoring.combine(Y, settings.alpha)
    X = normalise(bases, rng_)
    n_hold = max(1, int(round(settings.holdout_fraction * len(X))))
    perm = rng.permutation(len(X))
    run.timed("sampling", t0)
    return X, Y, y, perm[:n_hold], perm[n_hold:]


def _fit_surrogates(run: _Stages, settings: Settings, X, Y, y, hold, train, mlp_subprocess: bool):
    """LASSO, SVR and the MLP fitted on the training part, and Table I (held-out RMSE and SD at
    the settings' α): (table, the best model's name, name → fitted model)."""
    from app import surrogates  # here, not at the top: sklearn's estimators and torch cost 3 s to import

    models = {
        "lasso": surrogates.lasso(settings.lasso_alpha),
        "svr": surrogates.SubsampledSVR(C=settings.svr_c, epsilon=settings.svr_epsilon,
                                        max_train=settings.svr_max_train, random_state=settings.seed),
        "mlp": surrogates.mlp(hidden=settings.mlp_hidden, lr=settings.mlp_lr, epochs=settings.mlp_epochs,
                              batch=settings.mlp_batch, random_state=settings.seed, subprocess=mlp_subprocess),
    }
    table = {}
    for name, model in models.items():
        run.check()
        t0 = time.perf_counter()
        run.report(f"fitting {name}")(0.0)
        if name == "mlp":
            model.fit(X[train], Y[train], progress=run.report("fitting mlp"), cancel=run.cancel)
        else:
            model.fit(X[train], Y[train])
        run.report(f"fitting {name}")(1.0)
        resid = scoring.combine(model.predict(X[hold]), settings.alpha) - y[hold]  # Table I at the chosen α
        table[name] = {"rmse": float(np.sqrt(np.mean(resid**2))), "sd": float(np.std(resid))}
        run.timed(f"fit_{name}", t0)
    best = min(table, key=lambda k: table[k]["rmse"])
    return table, best, models


def _surrogate_search(run: _Stages, model, rng_: BaseRange, settings: Settings):
    """The surrogate over the settings.grid³ grid, both parts predicted (so any α): (grid (G, 3),
    predicted parts (G, 2), predicted score at α (G,), index of its optimum)."""
    t0 = time.perf_counter()
    grid = grid_bases(rng_, settings.grid)
    pred_parts = np.empty((len(grid), 2))
    report = run.report("surrogate grid search")
    for start in range(0, len(grid), GRID_CHUNK):
        run.check()
        pred_parts[start : start + GRID_CHUNK] = model.predict(normalise(grid[start : start + GRID_CHUNK], rng_))
        report(min(1.0, (start + GRID_CHUNK) / len(grid)))
    pred = scoring.combine(pred_parts, settings.alpha)
    run.timed("grid_surrogate", t0)
    return grid, pred_parts, pred, int(np.argmax(pred))


def _exact_grid(run: _Stages, score: Scorer, grid, pred_parts, i_opt: int, settings: Settings):
    """The exact score of the grid bases that can hold the optimum (:func:`exact_candidates`):
    (their indices, their parts (K, 2), their score at α (K,), the index of the best)."""
    t0 = time.perf_counter()
    cand = exact_candidates(pred_parts, settings.grid, i_opt)
    cand_parts = score.parts(grid[cand], progress=run.report("exact grid"), cancel=run.cancel)
    exact = scoring.combine(cand_parts, settings.alpha)
    run.timed("grid_exact", t0)
    return cand, cand_parts, exact, int(cand[int(np.argmax(exact))])


def _refined(run: _Stages, score: Scorer, starts: dict, rng_: BaseRange, grid: int, answer: ArmResult | None):
    """Exact refinement from each start (name → base), the better kept; the answer's refined base
    stays unless beaten by more than ANSWER_KEPT_WITHIN: (base (3,), exact score, start's name)."""
    t0 = time.perf_counter()
    run.check()
    refined = {name: refine(score, b, rng_, grid) for name, b in starts.items()}
    best = max(refined, key=lambda k: refined[k][1])
    if answer is not None and refined[best][1] <= answer.refined.exact + ANSWER_KEPT_WITHIN:
        best = answer.refined.start
        refined[best] = (answer.refined.to_array(), answer.refined.exact)
    run.timed("refine", t0)
    return (*refined[best], best)


def _how_far_off(run: _Stages, score: Scorer, settings: Settings, rng_: BaseRange, base, exact: float,
                 answer: ArmResult | None):
    """The tolerance at the refined base and its robust alternative, or the answer's where its
    base was kept (answer None otherwise): (tolerances, RobustResult or None)."""
    if answer is not None:
        return answer.tolerance, answer.robust
    t0 = time.perf_counter()
    tolerance = tol.tolerances(score, base, settings.tolerance_levels, reference=exact)
    run.timed("tolerance", t0)
    t0 = time.perf_counter()
    robust_result = robust_at(score, settings, rng_, base)
    if robust_result is not None:
        run.timed("robust", t0)
    return tolerance, robust_result


def optimize_arm(
    arm: str,
    pattern: WorkingPattern,
    settings: Settings,
    test_pattern: WorkingPattern | None = None,
    progress=None,
    cancel=None,
    mlp_subprocess: bool = False,
    answer: ArmResult | None = None,
) -> ArmResult:
    """The whole optimisation for one arm; see the module docstring. mlp_subprocess: train
    the MLP in a child process (what optimize_arms does when arms run side by side).
    answer: this arm's :func:`answer_arm` under the same settings, or None; it stays the
    refined base unless a refinement here beats it by more than ANSWER_KEPT_WITHIN, and its
    exact candidates join the result's."""
    if arm not in settings.ranges:
        raise ValueError(f"no base range for arm {arm!r}")
    if len(pattern.rep_positions) == 0:
        raise ValueError(f"{arm} arm: the working pattern has no representative poses")
    rng_ = settings.ranges[arm]
    rng = np.random.default_rng(settings.seed)
    score = Scorer(pattern, settings, arm)
    run = _Stages(arm, progress, cancel)

    X, Y, y, hold, train = _dataset(run, score, rng_, rng, settings)
    table, best_name, models = _fit_surrogates(run, settings, X, Y, y, hold, train, mlp_subprocess)
    grid, pred_parts, pred, i_opt = _surrogate_search(run, models[best_name], rng_, settings)
    b_opt = grid[i_opt]
    exact_opt = float(score(b_opt[None])[0])
    cand, cand_parts, exact_grid, i_best = _exact_grid(run, score, grid, pred_parts, i_opt, settings)
    b_ref, exact_ref, refined_from = _refined(run, score, {"surrogate optimum": b_opt, "exact grid best": grid[i_best]},
                                              rng_, settings.grid, answer)
    t0 = time.perf_counter()
    contour = maps.contour(score, models[best_name], rng_, b_ref[2], settings.contour_resolution)
    run.timed("contour", t0)
    kept_answer = answer is not None and refined_from == answer.refined.start
    tolerance, robust_result = _how_far_off(run, score, settings, rng_, b_ref, exact_ref,
                                            answer if kept_answer else None)
    with_answer = answer is not None
    result = ArmResult(
        arm=arm,
        optimum=ScoredBase(BasePose.from_array(b_opt), exact_opt, predicted=float(pred[i_opt])),
        refined=ScoredBase(BasePose.from_array(b_ref), exact_ref, start=refined_from),
        grid_exact_best=ScoredBase(BasePose.from_array(grid[i_best]), float(exact_grid.max()), checked=int(len(cand))),
        regressors=table,
        best_model=best_name,
        reachability=score.reachability(b_ref),
        contour=contour,
        timings_s={**answer.timings_s, **run.timings} if with_answer else run.timings,
        alpha=settings.alpha,
        candidates=np.concatenate([answer.candidates, grid[cand]]) if with_answer else grid[cand],
        candidate_parts=np.concatenate([answer.candidate_parts, cand_parts]) if with_answer else cand_parts,
        tolerance=tolerance,
        robust=robust_result,
    )
    if test_pattern is not None:  # validation on unseen test tasks, Table II
        t0 = time.perf_counter()
        run.check()
        result.random = validate(b_ref, test_pattern, settings, arm, rng)
        run.timed("validation", t0)
        result.timings_s["validation"] = run.timings["validation"]
    result.warnings = checks.result_warnings(arm, result, settings)
    run.report(DONE)(1.0)
    return result


def optimize_arms(
    patterns: dict,
    settings: Settings,
    progress=None,
    cancel=None,
    workers: int = 2,
    answers: dict[str, ArmResult] | None = None,
) -> dict[str, ArmResult]:
    """:func:`optimize_arm` for several arms at once: ``patterns`` maps arm → (training
    pattern, test pattern or None); returns arm → ArmResult, in the order given. answers:
    arm → :func:`answer_arm` result, passed on to each arm's optimize_arm.

    The arms run in ``workers`` threads (app.side_by_side). Their single-threaded stages (the SVR
    in scikit-learn's libsvm, which releases the GIL; the MLP, in a child process each) then
    use a core each, while the scoring kernels, which use every core, take turns (see
    ``scoring.launch``). ``progress`` is called from the worker threads and must be
    thread-safe. A failure in one arm cancels the others and is raised.
    """
    side_by_side = workers > 1 and len(patterns) > 1
    # A child process costs ~1 s to start (torch): worth it for long trainings only.
    side_by_side_mlp = side_by_side and settings.mlp_epochs * settings.samples >= MLP_SUBPROCESS_WORK

    def run(arm, stop):
        wp, wpt = patterns[arm]
        return optimize_arm(arm, wp, settings, wpt, progress=progress, cancel=stop,
                            mlp_subprocess=side_by_side_mlp, answer=(answers or {}).get(arm))

    return per_arm(run, patterns, workers, cancel)


def validate(base, test_pattern: WorkingPattern, settings: Settings, arm: str, rng) -> dict:
    """Exact test-pattern score at ``base`` against uniform random placements in the range."""
    score = Scorer(test_pattern, settings, arm)
    random_bases = uniform_bases(settings.n_random, settings.ranges[arm], rng)
    rand = score(random_bases)
    at_opt = float(score(np.asarray(base)[None])[0])
    mean = float(rand.mean())
    return {
        "n": int(settings.n_random),
        "mean": mean,
        "sd": float(rand.std()),
        "optimum_exact": at_opt,
        "optimum_percentile": float(100.0 * np.mean(rand < at_opt)),
        "improvement_pct": float(100.0 * (at_opt - mean) / mean) if mean > 0 else float("nan"),
        "reachability": score.reachability(base),
    }
