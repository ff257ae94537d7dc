"""The README's result tables from a `cogmap bench --report` JSON file.

    python3 tests/scripts/bench_tables.py k.json [--groups]

Prints the per-world/variation markdown table (pass, e median and range,
P/P_min and coverage medians, t90, contacts, top modelling outcomes), the
totals line, how many learned maps keep P <= 1.5 P_min, and the speed-up
range. With --groups, also the pass rate of the `khepera` suite's groups
(built-in worlds, generated worlds, each variation).
"""
import json
import statistics as st
import sys

path = sys.argv[1]
r = json.load(open(path))
s = r["summary"]


def top_outcomes(m):
    modelled = m.get("modelled", 0)
    aborts = sorted(
        ((k, v) for k, v in m.items() if k != "modelled" and v > 0),
        key=lambda kv: (-kv[1], kv[0]),
    )[:2]
    return f"modelled {modelled}" + "".join(
        ("; " if i == 0 else ", ") + f"{k} {v}" for i, (k, v) in enumerate(aborts)
    )


print("| world | variation | pass | e median [range] | P/P_min median | coverage median "
      "| t₉₀ median s (runs) | contacts | top modelling outcomes |")
print("|---|---|---|---|---|---|---|---|---|")
for g in s["groups"]:
    e = g["error"]
    t90 = g["time_to_90"]
    t = f"{t90['median']:.0f}" if g["reached_90"] else "–"
    print(
        f"| {g['world']} | {g['variation']} | {g['passed']}/{g['runs']} "
        f"| {e['median']:.3f} [{e['min']:.3f}–{e['max']:.3f}] "
        f"| {g['partitions_over_p_min']['median']:.2f} | {g['coverage']['median']:.2f} "
        f"| {t} ({g['reached_90']}) | {g['collisions']} | {top_outcomes(g['modelling'])} |"
    )
print()
print(f"All: {s['passed']}/{s['runs']} runs pass.")

reports = [x["report"] for x in r["runs"] if x["report"]]
passing = [x["report"] for x in r["runs"] if x["pass"] and x["report"]]
ratios = [p["partitions_over_p_min"] for p in passing if p["partitions_over_p_min"] is not None]
if ratios:
    within = sum(1 for q in ratios if q <= 1.5)
    print(
        f"Passing maps with P <= 1.5 P_min: {within} of {len(ratios)} "
        f"(median {st.median(ratios):.2f}, worst {max(ratios):.2f})."
    )
speed = [p["speedup"] for p in reports if p.get("speedup")]
if speed:
    print(f"Speed-up: {min(speed):.0f}–{max(speed):.0f}× real time (median {st.median(speed):.0f}×).")
empty = sum(1 for p in reports if p["obstacles_modelled"] == 0)
print(f"Runs that modelled nothing: {empty} of {len(reports)}.")

if "--groups" in sys.argv:
    builtin = {"lab", "khepera-rooms", "khepera-blocks", "khepera-maze", "khepera-test-a", "khepera-test-b"}
    rows = {}
    for x in r["runs"]:
        w, v = x["world"], x["variation"]
        if v == "base":
            key = "built-in and training/test worlds" if w in builtin else "generated worlds"
        else:
            key = f"variation {v}"
        rows.setdefault(key, []).append(x)
    print()
    print("| group | pass | e median |")
    print("|---|---|---|")
    for key, xs in rows.items():
        es = [x["report"]["error"] if x["report"] else 1.0 for x in xs]
        print(f"| {key} | {sum(x['pass'] for x in xs)}/{len(xs)} | {st.median(es):.3f} |")
