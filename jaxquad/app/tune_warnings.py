"""What a tuning run warns about: best validated gains that diverge on validation samples, and a
gradient that has been zero for several iterations (the gains then do not move). ``jaxquad tune``
prints them with its progress and writes them into report.json."""

from __future__ import annotations

__all__ = ["ZERO_GRADIENT_ITERATIONS", "warnings"]

ZERO_GRADIENT_ITERATIONS = 3  # consecutive iterations of zero gradient that are warned about


def _diverging_best(history: list) -> str | None:
    validated = [r for r in history if "validation" in r]
    if not validated:
        return None
    best = min(validated, key=lambda r: r["validation"]["loss"])
    diverged = best["validation"]["diverged"]
    if not diverged:
        return None
    return (
        f"the best validated gains (iteration {best['iteration']}) diverge on {diverged} validation "
        "sample(s); do not fly them without checking"
    )


def _zero_gradient(history: list) -> str | None:
    run = start = 0
    for record in history:
        if record.get("grad_norm") == 0.0:
            run, start = run + 1, start if run else record["iteration"]
            if run >= ZERO_GRADIENT_ITERATIONS:
                return (
                    f"the gradient has been zero since iteration {start}: the gains do not move (every "
                    "training sample diverged, or the tuned gains do not act on the objective)"
                )
        else:
            run = 0
    return None


def warnings(history: list) -> list:
    """The warnings of a tuning run's history so far (one line each)."""
    return [text for text in (_diverging_best(history), _zero_gradient(history)) if text is not None]
