"""Design tables of both sources, recomputed from plant/ and controllers/ and shown beside the printed values.

* CED gains, paper Tables 3 (rigid arm, theta_2e = 0 and 0.1) and 4 (flexible arm): :func:`ced_tables`;
* Ch. 5 gains from poles and the P blocks of eq 5.43 for Cases 1, 2 and 3b: :func:`ch5_tables`;
* Ch. 4 Table 4.1, inaccessible positions of the 3-link arm on a grid (plant.ch4.scan_inaccessible):
  :func:`table_4_1`;
* the rotation matrices of plant.description against the report's convention (Ch. 2): :func:`rotation_check`.

The printed values are the sources' (reference notes ced-modal-2link.md, controllers-ch5.md §10-11,
models-ch2-4.md §3.6); every "computed" entry is computed here when the function is called.
"""
from __future__ import annotations

from functools import lru_cache

import math

import numpy as np

from plant.presets import CH6_PAYLOAD_TRUE

__all__ = ["ced_tables", "ch5_tables", "table_4_1", "rotation_check", "y2_y3_inaccessible", "render_all",
           "CH6_PAYLOAD_TRUE", "TABLE3_PRINTED", "TABLE4_PRINTED",
           "CH5_P_PRINTED", "CH5_GAINS_PRINTED"]

# ----------------------------------------------------------------------------------------- printed values
TABLE3_PRINTED = {  # paper Table 3: Kp is shared, Kv per theta_2e
    "Kp": np.array([[289.0, 0.1156], [0.1156, 121.0]]),
    0.0: np.array([[12.5539, 3.8761], [3.8809, 4.6529]]),
    0.1: np.array([[12.8466, 4.1178], [4.1223, 4.5648]]),
}
TABLE4_PRINTED = {  # paper Table 4 (flexible arm, theta_2e = 0); Kv row 2 garbled in the text
    "Kp": np.array([[324.0, 0.1156], [0.1156, 144.0]]),
    "Kv_row1": np.array([13.3406, 4.1638]),
}
CH5_GAINS_PRINTED = {  # controllers-ch5.md C1-C2: poles -> (Kp, Kv, KI)
    (-3, -6, -7): (-81, -16, 126), (-3, -4, -5): (-47, -12, 60), (-1, -2, -3): (-11, -6, 6),
}
CH6_GAINS_PRINTED = {(-3, -4): (7, 12), (-1, -2): (3, 2)}  # adaptive-ch6.md claim 4: (Kp, KI)
CH5_P_PRINTED = {  # (nominal, vibratory) diagonal value per block; L2702, L2947, L3217
    "case1": {"P1": ("19499", "37.57"), "P2": ("824.4", "1.56"), "P3": ("-16779", "-26.52"),
              "P4": ("82.78", ".16"), "P5": ("-396.8", "-.40"), "P6": ("136022", "299")},
    "case2": {"P1": ("19380", "2"), "P2": ("654.8", ".15"), "P3": ("-25774", "-1.15"),
              "P4": ("262.9", ".11"), "P5": ("-833.3", "-.08"), "P6": ("78452", "1.82")},
    "case3b": {"P1": ("19380", "200"), "P2": ("654.8", "15"), "P3": ("-25774", "-115"),
               "P4": ("262.9", "10.83"), "P5": ("-833.3", "-8.33"), "P6": ("78452", "181.67")},
}


def _printed_tol(text: str) -> float:
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 10.0 ** -decimals


# ------------------------------------------------------------------------------------------------- CED
@lru_cache(maxsize=None)
def ced_tables() -> dict:
    """Table 3 (both theta_2e) and Table 4 recomputed; returns computed matrices and max relative errors."""
    from controllers.ced import ced_design_twolink

    out = {}
    for th in (0.0, 0.1):
        d = ced_design_twolink((289.0, 121.0), theta_2e=th)
        printed = TABLE3_PRINTED[th]
        out[("table3", th)] = {
            "Kp": d.Kp, "Kv": d.Kv,
            "rel_Kv": float(np.max(np.abs(d.Kv - printed) / np.abs(printed))),
            "rel_Kp": float(np.max(np.abs(d.Kp - TABLE3_PRINTED["Kp"]) / np.abs(TABLE3_PRINTED["Kp"]))),
        }
    d = ced_design_twolink((324.0, 144.0), theta_2e=0.0)
    out["table4"] = {
        "Kp": d.Kp, "Kv": d.Kv,
        "rel_Kv_row1": float(np.max(np.abs(d.Kv[0] - TABLE4_PRINTED["Kv_row1"]) / TABLE4_PRINTED["Kv_row1"])),
        "rel_Kp": float(np.max(np.abs(d.Kp - TABLE4_PRINTED["Kp"]) / np.abs(TABLE4_PRINTED["Kp"]))),
    }
    return out


# -------------------------------------------------------------------------------------------------- Ch. 5
def _ch5_case(name):
    from controllers.design import diag_gains

    if name == "case1":
        g = diag_gains((-3, -6, -7), 6, None, 6)
        Q = ([1e5] * 6 + [200] * 6, [1e3] * 6 + [2] * 6, [1e5] * 6 + [100] * 6)
    elif name == "case2":
        g = diag_gains((-3, -4, -5), 6, (-1, -2, -3), 7)
        Q = ([1e4] * 6 + [1] * 7, [5e3] * 6 + [1] * 7, [1e5] * 6 + [1] * 7)
    else:  # case3b: vibratory Q x 100
        g = diag_gains((-3, -4, -5), 6, (-1, -2, -3), 7)
        Q = ([1e4] * 6 + [100] * 7, [5e3] * 6 + [100] * 7, [1e5] * 6 + [100] * 7)
    return g, Q


@lru_cache(maxsize=None)
def ch5_tables() -> dict:
    """Gains from poles (Ch. 5 and Ch. 6) and the P blocks of eq 5.43 per case, with printed comparisons."""
    from controllers.design import gains_from_poles, lyapunov_p, p_blocks

    gains = {}
    for poles, printed in CH5_GAINS_PRINTED.items():
        g = gains_from_poles(poles)
        gains[poles] = {"computed": (g.Kp, g.Kv, g.KI), "printed": printed, "KpKv_minus_KI": g.Kp * g.Kv - g.KI}
    for poles, printed in CH6_GAINS_PRINTED.items():
        g = gains_from_poles(poles)
        gains[poles] = {"computed": (g.Kp, g.KI), "printed": printed}
    P = {}
    for case in CH5_P_PRINTED:
        g, Q = _ch5_case(case)
        Pm = lyapunov_p(g.Kp, g.Kv, g.KI, Q)
        blocks = p_blocks(Pm)._asdict()
        rows = []
        for block, (nom, vib) in CH5_P_PRINTED[case].items():
            d = blocks[block]
            for part, text, value in (("nominal", nom, d[0]), ("vibratory", vib, d[-1])):
                dev = abs(float(value) - float(text))
                rows.append({"block": block, "part": part, "printed": text, "computed": float(value),
                             "within_last_digit": dev <= _printed_tol(text), "deviation": dev})
        P[case] = {"rows": rows, "min_eig": float(np.min(np.linalg.eigvalsh(Pm))), "P": Pm}
    return {"gains": gains, "P": P}


# -------------------------------------------------------------------------------------------------- Ch. 4
GRID = (0, 30, 45, 90, 135, 180, 270)
SIX = ("x1", "y1", "x2", "z2", "x3", "z3")
ALL8 = ("x1", "y1", "x2", "y2", "z2", "x3", "y3", "z3")
SUBSETS = {"x1": ("x1",), "x1y1": ("x1", "y1"), "x1y1x2z2": ("x1", "y1", "x2", "z2"), "6": SIX, "8": ALL8,
           "y1": ("y1",), "x2": ("x2",), "x2z2": ("x2", "z2"), "z2": ("z2",), "x3": ("x3",),
           "x3z3": ("x3", "z3"), "z3": ("z3",)}


def _s(t):
    return t % 180 == 0


def _c(t):
    return (t - 90) % 180 == 0


# Table 4.1 (a)-(f) AS PRINTED (models-ch2-4.md §3.6, lines 1432-1476): mode, spring subset, text, condition.
TABLE_4_1_PRINTED = [
    ("x1", "x1", "s2 = 0 and s3 = 0", lambda a, b: _s(a) and _s(b)),
    ("x1", "x1y1", "s2 = 0 and s3 = 0", lambda a, b: _s(a) and _s(b)),
    ("x1", "x1y1x2z2", "s2 = 0 and s3 = 0", lambda a, b: _s(a) and _s(b)),
    ("x1", "6", "s2 = 0 and s3 = 0", lambda a, b: _s(a) and _s(b)),
    ("x1", "8", "s2 = 0 and s3 = 0", lambda a, b: _s(a) and _s(b)),
    ("y1", "y1", "c2 = 0 and s3 = 0", lambda a, b: _c(a) and _s(b)),
    ("y1", "x1y1", "c2 = 0 and s3 = 0", lambda a, b: _c(a) and _s(b)),
    ("y1", "x1y1x2z2", "c2 = 0", lambda a, b: _c(a)),
    ("y1", "6", "c2 = 0", lambda a, b: _c(a)),
    ("y1", "8", "c2 = 0", lambda a, b: _c(a)),
    ("x2", "x2", "s2 = 0 and s3 = 0", lambda a, b: _s(a) and _s(b)),
    ("x2", "x2z2", "s2 = 0 and (s3 = 0 or c3 = 0)", lambda a, b: _s(a) and (_s(b) or _c(b))),
    ("x2", "x1y1x2z2", "s2 = 0 and (s3 = 0 or c3 = 0)", lambda a, b: _s(a) and (_s(b) or _c(b))),
    ("x2", "6", "s2 = 0 and (s3 = 0 or c3 = 0)", lambda a, b: _s(a) and (_s(b) or _c(b))),
    ("x2", "8", "s2 = 0 and (s3 = 0 or c3 = 0)", lambda a, b: _s(a) and (_s(b) or _c(b))),
    ("z2", "z2", "c2 = 0 and s3 = 0", lambda a, b: _c(a) and _s(b)),
    ("z2", "x2z2", "theta2 = 90/270 and theta3 = 0/180 (printed)", lambda a, b: _c(a) and _s(b)),
    ("z2", "x1y1x2z2", "c2 = 0", lambda a, b: _c(a)),
    ("z2", "6", "c2 = 0", lambda a, b: _c(a)),
    ("z2", "8", "c2 = 0", lambda a, b: _c(a)),
    ("x3", "x3", "(printed on the 90-deg grid) c2 = c3 = 0 or s2 = s3 = 0",
     lambda a, b: (_c(a) and _c(b)) or (_s(a) and _s(b))),
    ("x3", "x3z3", "(printed on the 90-deg grid) c2 = c3 = 0 or s2 = s3 = 0",
     lambda a, b: (_c(a) and _c(b)) or (_s(a) and _s(b))),
    ("x3", "6", "c2 = 0 or s3 = 0", lambda a, b: _c(a) or _s(b)),
    ("x3", "8", "c2 = 0 or s3 = 0", lambda a, b: _c(a) or _s(b)),
    ("z3", "z3", "c2 = 0 and s3 = 0", lambda a, b: _c(a) and _s(b)),
    ("z3", "x3z3", "c2 = 0 and s3 = 0", lambda a, b: _c(a) and _s(b)),
    ("z3", "6", "c2 = 0 or c3 = 0", lambda a, b: _c(a) or _c(b)),
    ("z3", "8", "c2 = 0 or c3 = 0", lambda a, b: _c(a) or _c(b)),
]


@lru_cache(maxsize=None)
def _scan(subset: str):
    from plant import ch4

    return ch4.scan_inaccessible(ch4.three_link(SUBSETS[subset]), GRID, GRID, theta1_deg=17.0)


def _fmt_set(points) -> str:
    if not points:
        return "none"
    return " ".join(f"({a},{b})" for a, b in sorted(points))


@lru_cache(maxsize=None)
def table_4_1() -> list[dict]:
    """Each printed Table 4.1 row beside the scanned set on the grid GRID x GRID (theta1 = 17 deg)."""
    rows = []
    for mode, subset, text, cond in TABLE_4_1_PRINTED:
        found = _scan(subset)[mode]
        printed = {(a, b) for a in GRID for b in GRID if cond(a, b)}
        rows.append({"mode": mode, "subset": subset, "printed": text, "agrees": found == printed,
                     "extra": sorted(found - printed), "missing": sorted(printed - found), "found": sorted(found)})
    return rows


def y2_y3_inaccessible() -> tuple[int, int]:
    scan = _scan("8")
    return len(scan["y2"]), len(scan["y3"])


def rotation_check(samples: int = 20, seed: int = 0) -> tuple[float, bool]:
    """(max |T'T - I| over ``samples`` random angles of Rot(X), Rot(Y), Rot(Z); whether Rot(Z)'s first column
    is [c, s, 0]): the report's rotation convention (models-ch2-4.md M-C1)."""
    from plant.description import rot_x, rot_y, rot_z

    rng = np.random.default_rng(seed)
    worst = 0.0
    for a in rng.uniform(-math.pi, math.pi, samples):
        for R in (rot_x(a), rot_y(a), rot_z(a)):
            worst = max(worst, float(np.max(np.abs(R.T @ R - np.eye(3)))))
    return worst, abs(rot_z(0.3)[1, 0] - math.sin(0.3)) < 1e-15


# ------------------------------------------------------------------------------------------------ render
def _m(a) -> str:
    a = np.atleast_2d(a)
    return "[" + "; ".join(", ".join(f"{x:.4f}" for x in row) for row in a) + "]"


def render_all() -> str:
    """Markdown of every recomputed design table, printed values beside computed ones."""
    L = ["### CED gains (paper Tables 3 and 4), recomputed from Table 1 and the Table-2 mid-trajectory point", "",
         "| table | theta_2e | matrix | printed | computed | max rel. deviation |", "|---|---|---|---|---|---|"]
    c = ced_tables()
    for th in (0.0, 0.1):
        r = c[("table3", th)]
        L.append(f"| 3 | {th} | Kp | {_m(TABLE3_PRINTED['Kp'])} | {_m(r['Kp'])} | {100 * r['rel_Kp']:.3f} % |")
        L.append(f"| 3 | {th} | Kv | {_m(TABLE3_PRINTED[th])} | {_m(r['Kv'])} | {100 * r['rel_Kv']:.3f} % |")
    r = c["table4"]
    L.append(f"| 4 | 0 | Kp | {_m(TABLE4_PRINTED['Kp'])} | {_m(r['Kp'])} | {100 * r['rel_Kp']:.3f} % |")
    L.append(f"| 4 | 0 | Kv | row 1 {_m(TABLE4_PRINTED['Kv_row1'])}, row 2 garbled | {_m(r['Kv'])} | "
             f"row 1: {100 * r['rel_Kv_row1']:.3f} % |")
    t = ch5_tables()
    L += ["", "### Ch. 5 / Ch. 6 gains from poles", "", "| poles | printed | computed | Kp Kv - KI |", "|---|---|---|---|"]
    for poles, g in t["gains"].items():
        comp = ", ".join(f"{x:g}" for x in g["computed"])
        extra = f"{g['KpKv_minus_KI']:g}" if "KpKv_minus_KI" in g else "(Ch. 6 form)"
        L.append(f"| {poles} | {g['printed']} | ({comp}) | {extra} |")
    L += ["", "### Ch. 5 P blocks (eq 5.43; diagonal value of the nominal and vibratory parts)", "",
          "| case | block | part | printed | computed | within one unit of the last printed digit |",
          "|---|---|---|---|---|---|"]
    for case, d in t["P"].items():
        for row in d["rows"]:
            ok = "yes" if row["within_last_digit"] else f"**no** (off by {row['deviation']:.4g})"
            L.append(f"| {case} | {row['block']} | {row['part']} | {row['printed']} | {row['computed']:.6g} | {ok} |")
    L += ["", "### Ch. 4 Table 4.1: inaccessible positions of the 3-link arm (grid theta2, theta3 in "
          f"{GRID} deg, theta1 = 17 deg)", "",
          "| mode | springs present | printed condition | scanned set agrees | extra (scanned, not printed) | "
          "missing (printed, not scanned) |", "|---|---|---|---|---|---|"]
    for row in table_4_1():
        L.append(f"| {row['mode']} | {row['subset']} | {row['printed']} | {'yes' if row['agrees'] else '**no**'} | "
                 f"{_fmt_set(row['extra'])} | {_fmt_set(row['missing'])} |")
    return "\n".join(L) + "\n"
