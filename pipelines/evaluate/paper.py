"""What the paper reports (section V), in our words, and how a result of ours is compared
with it. The paper gives trends for Figs. 7-9 (no numbers in its text) and numbers for
Table IV; those are the references the report puts beside ours."""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER", "TABLE_IV", "trend", "compare_trend"]

#: figure -> (the paper's statement, expected direction of success/accuracy with the factor)
PAPER: dict[str, tuple[str, int]] = {
    "clay": ("Fig. 7(a): the success rate falls as the clay fraction rises from 0.1 to 0.9 "
             "(more clutter and loss).", -1),
    "sand": ("Fig. 7(b): the success rate falls as the sand fraction rises from 0.1 to 0.9.", -1),
    "diameter": ("Fig. 8(a): the success rate rises with the object's diameter (stronger, clearer "
                 "hyperbolas).", +1),
    "depth": ("Fig. 8(b): the success rate falls with burial depth (attenuation, fainter hyperbolas).", -1),
    "fig9": ("Fig. 9: accuracy rises with RoI dimension; metal in dry sand is classified best; wet sand "
             "slightly worse; pavement and heterogeneous soil low.", +1),
    "fig10": ("Fig. 10: the combined reward (RoI + classification) converges best under every epsilon "
              "policy; epsilon decay converges fastest, then Q-learning, epsilon = 0.001, epsilon = 1.", 0),
    "headline": ("Section V / VI: AC-GPR beats the other GPR systems (conventional survey, random, "
                 "Q-learning) in detection success rate, classification accuracy and convergence.", 0),
}

#: Table IV: time steps to convergence, (row, reward) -> steps
TABLE_IV: dict[tuple[str, str], float] = {
    ("decay", "roi"): 1.53e3, ("decay", "class"): 1.34e3, ("decay", "combined"): 1.28e3,
    ("qlearning", "roi"): 3.56e3, ("qlearning", "class"): 4.07e3, ("qlearning", "combined"): 3.39e3,
    ("fixed", "roi"): 4.23e3, ("fixed", "class"): 4.19e3, ("fixed", "combined"): 4.04e3,
    ("random", "roi"): 7.27e3, ("random", "class"): 7.15e3, ("random", "combined"): 7.12e3,
}


def trend(x, y) -> dict:
    """Least-squares slope of ``y`` on ``x`` (units of y per unit of x), the change from the
    first to the last x, and the direction (+1, -1, or 0 when the slope's magnitude times the
    x range is below 5 points of y, i.e. flat)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 2 or np.ptp(x) == 0:
        return {"slope": 0.0, "change": 0.0, "direction": 0, "n": int(x.size)}
    order = np.argsort(x)
    x, y = x[order], y[order]
    slope = float(np.polyfit(x, y, 1)[0])
    direction = 0 if abs(slope) * float(np.ptp(x)) < 0.05 else int(np.sign(slope))
    return {"slope": slope, "change": float(y[-1] - y[0]), "direction": direction, "n": int(x.size)}


def compare_trend(factor: str, x, y_rate, what: str = "success rate") -> dict:
    """Our trend of a rate (fractions in [0, 1]) against the paper's direction for ``factor``:
    ``{"paper", "ours", "agrees", "sentence"}``."""
    text, expected = PAPER[factor]
    t = trend(x, y_rate)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y_rate, dtype=np.float64)
    words = {1: "rises", -1: "falls", 0: "stays flat (within 5 points)"}
    agrees = t["direction"] == expected
    lo, hi = (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)
    first = float(y[np.argmin(x)]) if y.size else float("nan")
    last = float(y[np.argmax(x)]) if y.size else float("nan")
    sentence = (f"Ours: the {what} {words[t['direction']]} from {100 * first:.0f} % at {lo:g} to "
                f"{100 * last:.0f} % at {hi:g} (least-squares slope {100 * t['slope']:+.0f} points per unit); "
                + ("this agrees with the paper." if agrees else "this differs from the paper."))
    return {"paper": text, "ours": t, "agrees": bool(agrees), "sentence": sentence}
