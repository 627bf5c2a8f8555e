"""``secondary compare --report A.json B.json``: two runs of a shot compared by their
reports, for regression tests of the tool itself (a new version, BLAS or machine).

Per character (matched by prim) the comparison checks what a regression looks like:

- **frames**: the same frame range and the same number of simulated frames;
- **convergence**: B has no more unconverged frames than A;
- **residuals**: B's largest constraint residual is at most ``ratio`` times A's, plus
  :data:`RESIDUAL_FLOOR` (residuals at round-off vary by orders of magnitude between
  builds and mean nothing);
- **iterations** and **timings**: B's mean Newton iterations and mean ms per frame are at
  most ``ratio`` times A's (being faster is never a failure).

B's largest secondary displacement against A's is shown, not checked: compare the
caches themselves (``secondary compare A.usd B.usd --tol X``) for the motion.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError

__all__ = ["ReportComparison", "compare_reports", "RESIDUAL_FLOOR", "DEFAULT_RATIO"]

#: constraint residuals below this (relative) are round-off: never a regression
RESIDUAL_FLOOR = 1e-12
#: default bound on B over A for residuals, iterations and timings
DEFAULT_RATIO = 2.0


def _read(path) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("report not found", path) from None
    except OSError as err:
        raise InputError(f"cannot read the report: {err.strerror or err}", path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"not a JSON report ({err})", path) from None
    if not isinstance(data, dict) or not isinstance(data.get("characters"), list):
        raise InputError("not a shot report: it has no 'characters' list", path)
    for i, c in enumerate(data["characters"]):
        if not isinstance(c, dict) or not isinstance(c.get("prim"), str):
            raise InputError("not a shot report: a character without a 'prim'", path,
                             f"characters[{i}]")
    return data


def _numbers(c: dict, key: str, path, prim: str) -> list:
    v = c.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, (int, float)) and
                                          not isinstance(x, bool) for x in v):
        raise InputError(f"'{key}' is not a list of numbers", path, prim)
    return v


def _mean(v) -> float:
    return float(sum(v) / len(v)) if v else 0.0


@dataclass
class ReportComparison:
    """Two reports side by side: one row per (character, metric), and what failed."""

    a: str
    b: str
    ratio: float
    rows: list = field(default_factory=list)      # dicts: prim, metric, a, b, ok
    failures: list = field(default_factory=list)  # strings

    @property
    def passed(self) -> bool:
        return not self.failures

    def _row(self, prim: str, metric: str, a, b, ok: bool, why: str = "") -> None:
        self.rows.append({"prim": prim, "metric": metric, "a": a, "b": b, "ok": bool(ok)})
        if not ok:
            self.failures.append(f"{prim}: {metric}: {why}")

    def lines(self) -> list[str]:
        """The table ``secondary compare --report`` prints, then the failures."""
        out = [f"comparing report {self.a} with {self.b} (ratio {self.ratio:g})"]
        wp = max([len("prim")] + [len(r["prim"]) for r in self.rows])
        wm = max([len("metric")] + [len(r["metric"]) for r in self.rows])
        out.append(f"  {'prim':<{wp}}  {'metric':<{wm}}  {'A':>12}  {'B':>12}  ok")
        for r in self.rows:
            fa, fb = (f"{v:.4g}" if isinstance(v, float) else str(v) for v in (r["a"], r["b"]))
            out.append(f"  {r['prim']:<{wp}}  {r['metric']:<{wm}}  {fa:>12}  {fb:>12}  "
                       f"{'yes' if r['ok'] else 'NO'}")
        out += [f"FAILED {f}" for f in self.failures]
        out.append("reports agree" if self.passed else f"{len(self.failures)} difference(s)")
        return out

    def as_dict(self) -> dict:
        return {"a": self.a, "b": self.b, "ratio": self.ratio, "passed": self.passed,
                "rows": self.rows, "failures": self.failures}


def compare_reports(a, b, ratio: float = DEFAULT_RATIO) -> ReportComparison:
    """Compare report B with report A (see the module docstring for what is checked).

    Raises
    ------
    InputError
        A file that is not a shot report, or a ratio below 1.
    """
    if not ratio >= 1.0:
        raise InputError(f"the ratio must be at least 1, got {ratio:g}", key="--ratio")
    A, B = _read(a), _read(b)
    res = ReportComparison(str(a), str(b), float(ratio))
    fa, fb = A.get("frames"), B.get("frames")
    res._row("shot", "frames", str(fa), str(fb), fa == fb, f"ranges differ: {fa} and {fb}")
    chars_a = {c["prim"]: c for c in A["characters"]}
    chars_b = {c["prim"]: c for c in B["characters"]}
    for prim in chars_a.keys() - chars_b.keys():
        res._row(prim, "present", "yes", "no", False, "missing from B")
    for prim in chars_b.keys() - chars_a.keys():
        res._row(prim, "present", "no", "yes", False, "not in A")
    for prim in [p for p in chars_a if p in chars_b]:
        ca, cb = chars_a[prim], chars_b[prim]
        get = {k: (_numbers(ca, k, a, prim), _numbers(cb, k, b, prim))
               for k in ("ms_per_frame", "newton_iterations", "constraint_residual",
                         "secondary_displacement")}
        na, nb = len(get["ms_per_frame"][0]), len(get["ms_per_frame"][1])
        res._row(prim, "frames simulated", na, nb, na == nb, f"{na} against {nb}")
        ua = sum(1 for ok in ca.get("converged", []) if not ok)
        ub = sum(1 for ok in cb.get("converged", []) if not ok)
        res._row(prim, "unconverged frames", ua, ub, ub <= ua, f"{ub} in B, {ua} in A")
        ra, rb = (max(v, default=0.0) for v in get["constraint_residual"])
        res._row(prim, "max residual", float(ra), float(rb),
                 rb <= ratio * ra + RESIDUAL_FLOOR,
                 f"{rb:.3g} in B, above {ratio:g} x {ra:.3g} (+{RESIDUAL_FLOOR:g})")
        for key, metric in (("newton_iterations", "mean iterations"),
                            ("ms_per_frame", "mean ms/frame")):
            ma, mb = (_mean(v) for v in get[key])
            res._row(prim, metric, ma, mb, mb <= ratio * ma or mb == 0.0,
                     f"{mb:.4g} in B, above {ratio:g} x {ma:.4g}")
        da, db = (max(v, default=0.0) for v in get["secondary_displacement"])
        res.rows.append({"prim": prim, "metric": "max secondary (not checked)",
                         "a": float(da), "b": float(db), "ok": True})
    return res
