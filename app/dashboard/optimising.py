"""Optimise (a part of :class:`app.dashboard.server.Dashboard`): the optimisation's submission, progress,
answer and result, on the optimisation worker."""

from __future__ import annotations

from app.dashboard.views import OptimumResult, View


class Optimising:
    """Optimise: a part of the Dashboard, which holds its state."""

    def submit_optimum(self) -> int:
        with self._submit_lock:
            try:
                view = self.read_view()
            except ValueError as exc:
                self.notify("Could not optimise", str(exc), error=True)
                return self.opt.generation
            budget = self.controls.g_budget.value
            with self._status_lock:
                self._optimising = view
                self._answered = False
                self.controls.g_cancel.disabled = False
                self.controls.g_optimise.disabled = True
                self._show_status(f"Optimising {view.recording} ({', '.join(view.arms)}; {budget}) — 0 %", 0.0)
            return self.opt.submit((view, budget))

    def _on_opt_progress(self, generation, label, overall) -> None:
        with self._status_lock:
            if self._optimising is not None:
                doing = "the exact answer is shown; the surrogates run" if self._answered else "optimising"
                self._show_status(f"{self._optimising.recording}: {doing}: {label} — {100 * overall:.0f} %", overall)

    def _on_opt_cancelled(self, generation, request) -> None:
        with self._status_lock:
            self._optimising = None
            self.controls.g_cancel.disabled, self.controls.g_optimise.disabled = True, False
            self._show_status(
                "Optimisation cancelled; the exact answer stays, without the surrogates."
                if self._answered
                else "Optimisation cancelled; the previous result stays.",
                0.0,
            )

    def _compute_optimum(self, request, cancel, progress) -> OptimumResult:
        """The optimisation worker's job: the exact answer is drawn as soon as it is known."""
        return self.session.compute_optimum(request, cancel, progress,
                                            on_answer=lambda result: None if cancel() else self._on_answer(result))

    def _on_answer(self, result: OptimumResult) -> None:
        with self._status_lock:
            if result.view is not self._optimising:  # another optimisation was submitted meanwhile
                return
            self.optimum = result
            self._answered = True
            self.controls.g_export.disabled = False
            self.controls.g_export.label = f"Export result ({result.recording}, answer)"
            self._show_status(f"{result.recording}: the exact answer is shown; the surrogates run.", 0.5)
        self._follow_optimum(result)

    def _follow_optimum(self, result: OptimumResult) -> None:
        """A new optimum (on the optimisation worker): pose its ghosts here, draw, and let the
        clearance worker follow."""
        res = self.last_result
        if res is not None:
            self._opt_ghosts = self.session.ghosts(result, res.view)
        self.redraw()
        if res is not None:
            self.pairs.submit((res, self._optimum_for(res.view)))

    def _on_optimum(self, generation, request, result: OptimumResult) -> None:
        self.optimum = result
        with self._status_lock:
            self._optimising = None
            c = self.controls
            c.g_cancel.disabled, c.g_optimise.disabled, c.g_export.disabled = True, False, False
            c.g_export.label = f"Export result ({result.recording})"
            self._show_status(f"Optimum found for {result.recording}.", 1.0)
        self._follow_optimum(result)  # the ghosts, the clearance, and the pair at the α on screen
        warnings = [w for r in result.arms.values() for w in r.warnings] + (
            result.pair.warnings() if result.pair else []
        )
        if warnings:
            self.notify(f"Check the optimum for {result.recording}", "\n\n".join(warnings), error=True)

    def _optimum_for(self, view: View, compute: bool = True):
        """The optimum to draw for the recording on screen: this session's own optimisation of
        it, else the study's result for it (serve --study; compute False: only if a worker has
        read it already), else None."""
        if self.optimum is not None and self.optimum.recording == view.recording:
            return self.optimum
        return self.study.optimum(view, compute) if self.study is not None else None
