"""The paper's claims, cell by cell, from a size sweep (docs/reproduction.md).

    python benchmarks/claims.py SWEEP.h5 [--markdown]

SWEEP.h5 is an ``auvsim sweep`` of fig. 5's scenario over ``initial.offset_m`` (20-100 m),
``vehicle.length_scale``, ``controller.model`` (lti, ltv) and ``controller.weights.mode``
(constant, state_dependent), optionally over further axes (``estimator.kind``,
``seafloor.model``): one table per combination of the further axes, one row per claim, one
column per size; then, per claim, the smallest size at which it holds and whether it holds at
every larger size too. A cell: "holds" or "fails", the verdict when it is not the claim's, and
(settling time s / input oscillation rad, over the whole run).

The paper's oscillation claims (figs. 5-7 and the conclusion) are about the input on the way to
the reference, so they are judged on the whole run's oscillation (``oscillation_rad``, the
measure of docs/model.md) against the verdict's threshold, not on the verdict, which since
issue 33 judges only the last 20 s (a run that hunts in the dive and is smooth at the end is
"converged").
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict

import h5py

OFF, SIZE, MODEL, MODE = "initial.offset_m", "vehicle.length_scale", "controller.model", "controller.weights.mode"
CONV = ("converged", "converged, oscillating")
OSCILLATION_MAX_RAD = 1.0  # the verdict's threshold (metrics.oscillation_max_rad, its default)


def _s(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def load(path):
    with h5py.File(path, "r") as f:
        t = f["cases"][()]
    names = t.dtype.names
    extra = [n for n in names if "." in n and n not in (OFF, SIZE, MODEL, MODE)]
    cases = defaultdict(dict)  # (extra values) -> {(L, model, mode, offset): row}
    for r in t:
        if not _s(r["key"]):
            continue
        ex = tuple(_s(r[n]) if r.dtype[n].kind in "SOU" else float(r[n]) for n in extra)
        cases[ex][(float(r[SIZE]), _s(r[MODEL]), _s(r[MODE]), float(r[OFF]))] = r
    return extra, cases


def _cell(r, holds: bool, show_verdict: bool) -> str:
    if r is None:
        return "-"
    v = _s(r["verdict"])
    fig = f"{float(r['settling_time_s']):.1f} / {float(r['oscillation_rad']):.1f}" if v in CONV else ""
    word = "holds" if holds else "fails"
    what = f": {v}" if (show_verdict or not holds) and v != "converged" else ""
    return f"{word}{what}" + (f" ({fig})" if fig else "")


def claims(c: dict, L: float) -> list[tuple[str, bool, str]]:
    """Every claim at size L: (claim, holds, cell)."""

    def row(model, mode, off):
        return c.get((L, model, mode, off))

    def verdict(r):
        return _s(r["verdict"]) if r is not None else "missing"

    def oscillates(r):
        return r is not None and float(r["oscillation_rad"]) > OSCILLATION_MAX_RAD

    out = []
    for text, (model, mode, off), test in (
        ("fig. 2: LTI converges from 20 m", ("lti", "constant", 20.0), lambda r: verdict(r) in CONV),
        ("fig. 3: LTI fails from 50 m", ("lti", "constant", 50.0), lambda r: verdict(r) not in CONV),
        ("fig. 4: LTV converges from 20 m", ("ltv", "constant", 20.0), lambda r: verdict(r) in CONV),
        (
            "fig. 5: LTV constant weight converges from 50 m, input oscillates",
            ("ltv", "constant", 50.0),
            lambda r: verdict(r) in CONV and oscillates(r),
        ),
        (
            "fig. 6: LTV state-dependent weight from 50 m, no oscillation",
            ("ltv", "state_dependent", 50.0),
            lambda r: verdict(r) in CONV and not oscillates(r),
        ),
        (
            "fig. 7: same from 100 m",
            ("ltv", "state_dependent", 100.0),
            lambda r: verdict(r) in CONV and not oscillates(r),
        ),
    ):
        r = row(model, mode, off)
        ok = r is not None and test(r)
        out.append((text, ok, _cell(r, ok, "oscillat" in text or "no osc" in text)))
    offs = sorted({k[3] for k in c if k[0] == L})
    conv = {
        (m, w): [o for o in offs if verdict(row(m, w, o)) in CONV]
        for m in ("lti", "ltv")
        for w in ("constant", "state_dependent")
    }
    a, b = conv[("ltv", "state_dependent")], conv[("lti", "constant")]
    ok = len(a) > len(b) and set(b) <= set(a)
    span = lambda xs: f"[{min(xs):g}, {max(xs):g}]" if xs else "none"  # noqa: E731
    out.append(
        (
            "conclusion: larger region of attraction (LTV state-dependent vs LTI constant)",
            ok,
            f"{'holds' if ok else 'fails'} ({span(a)} vs {span(b)})",
        )
    )
    smooth = [o for o in a if not oscillates(row("ltv", "state_dependent", o))]
    ok = bool(a) and smooth == a
    out.append(
        (
            "conclusion: no oscillation (LTV state-dependent, every converged offset)",
            ok,
            f"{'holds' if ok else 'fails'} (smooth {span(smooth)} of converged {span(a)})",
        )
    )
    rs, rc = row("ltv", "state_dependent", 50.0), row("ltv", "constant", 50.0)
    ts = float(rs["settling_time_s"]) if rs is not None and verdict(rs) in CONV else math.nan
    tc = float(rc["settling_time_s"]) if rc is not None and verdict(rc) in CONV else math.nan
    ok = math.isfinite(ts) and (not math.isfinite(tc) or ts < tc)
    out.append(
        (
            "conclusion: shorter convergence (state-dependent vs constant, 50 m)",
            ok,
            f"{'holds' if ok else 'fails'} ({ts:.1f} vs {'none' if not math.isfinite(tc) else format(tc, '.1f')} s)",
        )
    )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep")
    a = ap.parse_args()
    extra, cases = load(a.sweep)
    summary = {}
    for ex, c in sorted(cases.items()):
        sizes = sorted({k[0] for k in c})
        title = ", ".join(f"{n.rsplit('.', 1)[-1]} {v}" for n, v in zip(extra, ex)) or "the sweep"
        print(f"\n### {title}\n")
        print("| claim (paper) | " + " | ".join(f"L = {L:g}" for L in sizes) + " |")
        print("|---|" + "---|" * len(sizes))
        table = {L: claims(c, L) for L in sizes}
        for i, (text, _, _) in enumerate(table[sizes[0]]):
            print(f"| {text} | " + " | ".join(table[L][i][2] for L in sizes) + " |")
        for i, (text, _, _) in enumerate(table[sizes[0]]):
            holds = [L for L in sizes if table[L][i][1]]
            first = min(holds) if holds else None
            every = first is not None and all(table[L][i][1] for L in sizes if first <= L)
            summary.setdefault(text, {})[title] = "never" if first is None else f"{first:g}" + ("" if every else "*")
    print("\n### Smallest size at which each claim holds (* = not at every larger size)\n")
    titles = [
        ", ".join(f"{n.rsplit('.', 1)[-1]} {v}" for n, v in zip(extra, ex)) or "the sweep" for ex in sorted(cases)
    ]
    print("| claim | " + " | ".join(titles) + " |")
    print("|---|" + "---|" * len(titles))
    for text, by in summary.items():
        print(f"| {text} | " + " | ".join(by.get(t, "-") for t in titles) + " |")


if __name__ == "__main__":
    main()
