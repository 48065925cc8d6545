"""Write docs/dissertation_comparison.md: the Stratford protocols side by side per case, and one
row per qualitative claim of the dissertation's Chapter 4 with our measured result beside it.

Reads docs/protocol_comparison.json (``python docs/protocol_comparison.py``),
docs/case_results.json (``python docs/case_results.py``) and docs/keel_sequence.json
(``python docs/keel_sequence_study.py``); measures nothing itself.

    python docs/dissertation_comparison.py
"""

from __future__ import annotations

import json
from pathlib import Path

DOCS = Path(__file__).resolve().parent
SETUP_TEXT = {
    "old": "one suction peak per region, one L_lam law for both angles, frozen after 3 iterations, "
    "SLSQP continues",
    "new": "recovery per streamline, L_lam traced per angle (wing, keel; the fairing's already "
    "was), settled live, rerun from the original shape frozen",
}


def _fmt(values) -> str:
    return " / ".join(f"{v:.3f}" for v in values)


def protocol_table(rows: list[dict]) -> list[str]:
    out = [
        "| case | set-up | F before → after | G_M before | G_M after, frozen | G_M after, own live | "
        "feasible | status (iterations, phase-1 iterates) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["case"], r["setup"] != "old")):
        out.append(
            f"| {r['case']} | {r['setup']} | {r['F0']:.4g} → {r['F']:.4g} "
            f"({100 * (r['F'] / r['F0'] - 1):+.1f} %) | {_fmt(r['G_M0'])} | {_fmt(r['G_M_frozen'])} | "
            f"{_fmt(r['G_M_live'])} | {'yes' if r['feasible'] else 'no'} (G_crit {r['g_crit']:g}) | "
            f"{r['status']} ({r['n_iter']}, {r['n_free']}) |"
        )
    return out


def parameter_table(rows: list[dict]) -> list[str]:
    out = [
        "| case | set-up | angle | Cp,min start → frozen → final live (median over the region; range) "
        "| L_lam [m] start → frozen → final live |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["case"], r["setup"] != "old")):
        for a, (s0, sf, sl) in enumerate(zip(r["start_params"], r["frozen_params"], r["live_params"])):
            cps = " → ".join(
                f"{p['cp_min']:.3f} [{p['cp_min_lo']:.2f}, {p['cp_min_hi']:.2f}]" for p in (s0, sf, sl)
            )
            lams = " → ".join(f"{p['l_lam']:.3f}" for p in (s0, sf, sl))
            out.append(f"| {r['case']} | {r['setup']} | {a + 1} | {cps} | {lams} |")
    return out


def claims(rows: dict, cases: dict) -> list[str]:
    """(claim, measured, verdict) rows; "not measured" where nothing here measures it."""

    def widest(run: str) -> tuple[str, str]:
        c = cases.get(run)
        if c is None:
            return "not measured", "not measured"
        w = c["max_half_width_x_m"]
        moved = w["optimised"] - w["original"]
        text = (
            f"widest section x {w['original']:.3f} → {w['optimised']:.3f} m (the defaults, "
            f"docs/case_results.json {run})"
        )
        if moved < -0.01:  # forward by more than a centimetre (a node spacing is ~5 cm)
            return text, "matches"
        return text, f"differs: it moved {moved:+.3f} m ({'aft' if moved > 0 else 'less than 1 cm'})"

    out = ["| dissertation (Chapter 4) | measured here | verdict |", "|---|---|---|"]
    text, verdict = widest("hpv_fairing_b0")
    out.append(f"| fairing, b = 0: plateau, widest section moves forward | {text} | {verdict} |")
    text, verdict = widest("hpv_fairing_b-0.2")
    out.append(f"| fairing, b = −0.2: ramp, widest section forward | {text} | {verdict} |")
    wing = rows.get(("wing_fuselage", "new")) or rows.get(("wing_fuselage", "streamline"))
    if wing is not None:
        before, after, crit = wing["G_M0"][-1], wing["G_M_live"][-1], wing["g_crit"]
        verdict = "matches" if before > crit >= after else "differs"
        out.append(
            f"| wing–fuselage: root separation at 8° removed | G_M(8°) {before:.3f} → {after:.3f} with the "
            f"final shape's own parameters (G_crit {crit:g}, new protocol) | {verdict} |"
        )
    shape = (wing or {}).get("shape")
    if shape is None:
        out.append(
            "| wing–fuselage: fuselage indented above and below the wing | not measured | not measured |"
        )
    else:
        dy = shape["fuselage_dy_min_m"]
        both = dy["above"] < -1e-3 and dy["below"] < -1e-3
        verdict = (
            "matches"
            if both
            else (
                "differs: "
                + " and ".join(f"no indent {side}" for side in ("above", "below") if dy[side] >= -1e-3)
                + " the wing (the fuselage nodes there move out or stay: a fillet)"
            )
        )
        out.append(
            f"| wing–fuselage: fuselage indented above and below the wing | largest inward spanwise "
            f"move of the fuselage's patch nodes: {max(0.0, -1e3 * dy['above']):.1f} mm above, "
            f"{max(0.0, -1e3 * dy['below']):.1f} mm below (new protocol) | {verdict} |"
        )
    out.append(two_families_row(wing, rows.get(("wing_fuselage", "new-indented"))))
    keel = rows.get(("bulb_keel", "new"))
    if keel is not None:
        drop = 100 * (keel["F"] / keel["F0"] - 1)
        out.append(
            f"| keel: slower, smoother flow (lower Σ abs(∇Cp)) | F {keel['F0']:.4g} → "
            f"{keel['F']:.4g} ({drop:+.1f} %) "
            f"| {'matches' if drop < 0 else 'differs'} |"
        )
    sequence = cases.get("_keel_sequence")
    if sequence is not None:
        hf, fb = sequence["hull_fin"], sequence["fin_bulb"]
        gain1, gain2 = 100 * (1 - hf["F"] / hf["F0"]), 100 * (1 - fb["F"] / fb["F0"])
        out.append(
            f"| keel, as the dissertation ran it (hull–fin, then fin–bulb from its result): the "
            f"fin–bulb fairing already near optimal | stage 1 (hull–fin) F {hf['F0']:.4g} → "
            f"{hf['F']:.4g} ({-gain1:+.1f} %); stage 2 (fin–bulb) F {fb['F0']:.4g} → {fb['F']:.4g} "
            f"({-gain2:+.1f} %); feasible: {'yes' if hf['feasible'] and fb['feasible'] else 'no'} "
            f"(docs/keel_sequence_study.py) | "
            f"{'matches' if gain2 < 0.5 * gain1 else 'differs: stage 2 gains as much'} |"
        )
    moved = (keel or {}).get("shape", {}).get("max_displacement_m")
    if moved is None:
        out.append("| keel: fin–bulb fairing already near optimal | not measured | not measured |")
    else:
        hf, fb = moved.get("hull_fin", 0.0), moved.get("fin_bulb", 0.0)
        out.append(
            f"| keel: fin–bulb fairing already near optimal | largest node move: hull–fin "
            f"{100 * hf:.1f} cm, fin–bulb {100 * fb:.1f} cm (joint protocol, new set-up; the "
            f"dissertation's sequence, static_cases/keel_sequence.py, is not run here) | "
            f"{'matches' if fb < 0.5 * hf else 'differs: the fin–bulb fairing moves as much'} |"
        )
    return out


def two_families_row(original: dict | None, indented: dict | None) -> str:
    """The wing from its two start shapes (new set-up): two optima, or one."""
    claim = "| wing–fuselage: two solution families from different initial shapes | "
    if original is None or indented is None:
        return claim + "not measured | not measured |"
    import numpy as np

    gap = float(np.abs(np.subtract(original["k"], indented["k"])).max())
    both = original["feasible"] and indented["feasible"]
    text = (
        f"original start: F → {original['F']:.4g}; indented start: F {indented['F0']:.4g} → "
        f"{indented['F']:.4g}; final control points differ by up to {100 * gap:.1f} cm "
        f"(both feasible: {'yes' if both else 'no'}; new protocol)"
    )
    verdict = "matches" if both and gap > 0.01 else "differs: both starts end at the same shape"
    return claim + text + f" | {verdict} |"


def main() -> int:
    rows = json.loads((DOCS / "protocol_comparison.json").read_text())
    cases_path = DOCS / "case_results.json"
    cases = json.loads(cases_path.read_text()) if cases_path.exists() else {}
    sequence_path = DOCS / "keel_sequence.json"
    if sequence_path.exists():  # docs/keel_sequence_study.py
        cases["_keel_sequence"] = json.loads(sequence_path.read_text())
    by_key = {(r["case"], r["setup"]): r for r in rows}
    lines = [
        "# The case studies against the dissertation",
        "",
        "Generated by `python docs/dissertation_comparison.py` from docs/protocol_comparison.json,",
        "docs/case_results.json and docs/keel_sequence.json; do not edit by hand. Set-ups",
        "(docs/theory.md section 8):",
        "",
        *(f"- **{k}**: {v}" for k, v in SETUP_TEXT.items()),
        "",
        "## F and G_M per case",
        "",
        *protocol_table(rows),
        "",
        *(f"- {r['case']}, {r['setup']}: {r['note']}" for r in rows if r.get("note")),
        "",
        "## Stratford parameters: at the start, frozen, and the final shape's own",
        "",
        *parameter_table(rows),
        "",
        "With the recovery per streamline the Cp,min range includes panels upstream of their",
        "streamline's pressure minimum (there Cp,min is the panel's own Cp and G = 0).",
        "",
        "## The qualitative claims of Chapter 4",
        "",
        *claims(by_key, cases),
        "",
    ]
    (DOCS / "dissertation_comparison.md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
