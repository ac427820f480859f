#!/usr/bin/env python3
"""How the first touch decides whether can_in_bowl's can is knocked over.

Reads a JSON-lines file of `symflow eval --config twins --json` records of can_in_bowl, one per
method, each with a "method" field added (docs/figures/can_in_bowl-paper-touch-c6cc83c.jsonl),
and prints, per method and configuration, the episodes whose first touch had the tool centre
beyond / within 6 cm of the can's axis and how many of them tipped the can before lifting it,
the medians of the first touch's geometry, and two-sided rank-sum tests (Mann-Whitney U, normal
approximation with the tie correction): tipped against lifted episodes within a method, and
each method's first touches against the baseline's. Standard library only.

    python3 scripts/touch_analysis.py docs/figures/can_in_bowl-paper-touch-c6cc83c.jsonl
"""
import collections
import json
import math
import statistics
import sys

FAR_M = 0.06  # a first touch beyond this (tool centre to can axis) is a fingertip on its side


def rank_sum_p(a, b):
    """Two-sided p of the Mann-Whitney U test, normal approximation with ties (nan if empty)."""
    n1, n2 = len(a), len(b)
    if n1 == 0 or n2 == 0:
        return float("nan")
    values = sorted((v, k) for k, v in enumerate(list(a) + list(b)))
    ranks = [0.0] * (n1 + n2)
    i = 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1][0] == values[i][0]:
            j += 1
        for k in range(i, j + 1):
            ranks[values[k][1]] = (i + j) / 2 + 1
        i = j + 1
    u = sum(ranks[:n1]) - n1 * (n1 + 1) / 2
    n = n1 + n2
    ties = sum(c**3 - c for c in collections.Counter(list(a) + list(b)).values())
    var = n1 * n2 / 12 * ((n + 1) - ties / (n * (n - 1)))
    if var <= 0:
        return 1.0
    z = (u - n1 * n2 / 2) / math.sqrt(var)
    return math.erfc(abs(z) / math.sqrt(2))


def median(xs, scale=1.0):
    return statistics.median(xs) * scale if xs else float("nan")


def main(path):
    records = [json.loads(line) for line in open(path) if line.strip()]
    touched_e = {}
    for rec in records:
        method = rec.get("method")
        if method is None:
            sys.exit(f"{path}: a record has no 'method' field")
        for cfg in ("e", "g_r"):
            r = rec[cfg]
            d = r["diagnostics"]
            n = len(r["score"])
            tipped = [i for i in range(n) if d["tipped_at_s"][i] >= 0 and r["score"][i] == 0]
            lifted = [i for i in range(n) if r["score"][i] > 0]
            touched = [i for i in range(n) if d["touched_at_s"][i] >= 0]
            far = [i for i in touched if d["touch_tcp_dxy_m"][i] > FAR_M]
            near = [i for i in touched if d["touch_tcp_dxy_m"][i] <= FAR_M]
            parts = collections.Counter(
                (int(d["touch_part"][i]), int(d["touch_near_arm"][i])) for i in touched)

            def col(name, idx):
                return [d[name][i] for i in idx]

            print(f"{method} {cfg}: {len(touched)}/{n} touched (part, near arm: {dict(parts)}); "
                  f"first touch > {100 * FAR_M:.0f} cm: {len(far)}, "
                  f"{len(set(far) & set(tipped))} tipped; <=: {len(near)}, "
                  f"{len(set(near) & set(tipped))} tipped; lifted {len(lifted)}")
            for name, scale, unit in (("touch_tcp_dxy_m", 100, "cm"), ("touch_tcp_dz_m", 100, "cm"),
                                      ("touched_at_s", 1, "s"), ("touch_tcp_speed_mps", 1, "m/s"),
                                      ("touch_grip_open", 1, ""), ("can_half_height_m", 1000, "mm"),
                                      ("can_radius_m", 1000, "mm"), ("can_mass_kg", 1, "kg")):
                print(f"  {name:20s} median all {median(col(name, touched), scale):7.3f} "
                      f"tipped {median(col(name, tipped), scale):7.3f} "
                      f"lifted {median(col(name, lifted), scale):7.3f} {unit:3s} "
                      f"p = {rank_sum_p(col(name, tipped), col(name, lifted)):.2g}")
            if cfg == "e":
                touched_e[method] = (d, touched)
    if "baseline" in touched_e:
        b, tb = touched_e["baseline"]
        for method, (d, t) in touched_e.items():
            if method == "baseline":
                continue
            ps = ", ".join(
                f"{name} p = {rank_sum_p([d[name][i] for i in t], [b[name][i] for i in tb]):.2g}"
                for name in ("touch_tcp_dxy_m", "touch_tcp_dz_m", "touched_at_s",
                             "touch_tcp_speed_mps"))
            print(f"{method} against the baseline, first touches in e: {ps}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
