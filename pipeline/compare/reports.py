"""``secondary compare --report A.json B.json``: two runs of a shot compared by their
reports, for regression tests of the tool itself (a new version, BLAS or machine).

First it checks that the two reports are of the same shot and config: the same shot
name, the same effective config (``provenance.config_sha256``), the same frame range and
the same characters. Reports that differ there are of different shots (or of one shot
run two ways, a full solve against a subspace one): their numbers say nothing about a
regression, so they are not compared, and the comparison fails saying so.

Then, per character (matched by prim), it checks what a regression looks like:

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
from .limits import check_ratio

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
    same_shot: bool = True                        # same shot and config: numbers compared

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
        cells = [tuple(f"{v:.4g}" if isinstance(v, float) else
                       _short(str(v)) if r["metric"] == "config_sha256" else str(v)
                       for v in (r["a"], r["b"])) for r in self.rows]
        wv = max([12] + [len(c) for pair in cells for c in pair])
        out.append(f"  {'prim':<{wp}}  {'metric':<{wm}}  {'A':>{wv}}  {'B':>{wv}}  ok")
        for r, (fa, fb) in zip(self.rows, cells):
            out.append(f"  {r['prim']:<{wp}}  {r['metric']:<{wm}}  {fa:>{wv}}  {fb:>{wv}}  "
                       f"{'yes' if r['ok'] else 'NO'}")
        out += [f"FAILED {f}" for f in self.failures]
        if not self.same_shot:
            out.append("the reports are not of the same shot and config: their numbers are "
                       "not compared")
        out.append("reports agree" if self.passed else f"{len(self.failures)} difference(s)")
        return out

    def as_dict(self) -> dict:
        return {"a": self.a, "b": self.b, "ratio": self.ratio, "passed": self.passed,
                "same_shot": self.same_shot, "rows": self.rows, "failures": self.failures}


def _short(text: str, width: int = 12) -> str:
    """A digest as the printed table and messages show it: its first `width` characters."""
    return text if len(text) <= width else text[:width]


def _config_digest(report: dict):
    prov = report.get("provenance")
    return prov.get("config_sha256") if isinstance(prov, dict) else None


def compare_reports(a, b, ratio: float = DEFAULT_RATIO) -> ReportComparison:
    """Compare report B with report A (see the module docstring for what is checked).

    Raises
    ------
    InputError
        A file that is not a shot report, or a ratio below 1 or not finite.
    """
    ratio = check_ratio(ratio)
    A, B = _read(a), _read(b)
    res = ReportComparison(str(a), str(b), float(ratio))
    # the same shot and config first: numbers of two different shots mean nothing
    na, nb = A.get("shot"), B.get("shot")
    res._row("shot", "name", str(na), str(nb), na == nb, f"{na!r} against {nb!r}")
    ca, cb = _config_digest(A), _config_digest(B)
    res._row("shot", "config_sha256", str(ca), str(cb), ca == cb,
             f"the effective configs differ ({_short(str(ca))} against {_short(str(cb))})")
    fa, fb = A.get("frames"), B.get("frames")
    res._row("shot", "frames", str(fa), str(fb), fa == fb, f"ranges differ: {fa} and {fb}")
    chars_a = {c["prim"]: c for c in A["characters"]}
    chars_b = {c["prim"]: c for c in B["characters"]}
    for prim in sorted(chars_a.keys() - chars_b.keys()):
        res._row(prim, "present", "yes", "no", False, "missing from B")
    for prim in sorted(chars_b.keys() - chars_a.keys()):
        res._row(prim, "present", "no", "yes", False, "not in A")
    if res.failures:
        res.same_shot = False
        return res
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
