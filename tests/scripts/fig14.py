"""Fig. 14 over a suite: per world, the median over seeds of U_m(t) for each
explorer on a 10 s grid (U_m(t): the value after the last selection at or
before t), compared from the latest first selection of any run of the two
explorers on; and the median time to 95 % coverage."""
import json, sys, statistics as st, collections
r = json.load(open(sys.argv[1]))
T = r['duration_s']
runs = collections.defaultdict(lambda: collections.defaultdict(list))
for x in r['runs']:
    runs[x['world']][x['explorer']].append(x['report'])
def at(curve, t):
    v = None
    for tt, u in curve:
        if tt <= t: v = u
        else: break
    return v
def med_t95(reps):
    v = [x['time_to_coverage']['95'] if x['time_to_coverage']['95'] is not None else float('inf') for x in reps]
    return st.median(v)
below_all = 0; worlds = 0; frac = []; t95_ok_r = 0; t95_ok_f = 0; t95_r_n = 0; t95_f_n = 0; t95_same_r = 0; rows = []
for w, ex in sorted(runs.items()):
    a, rnd = ex.get('active', []), ex.get('random', [])
    if not a or not rnd: continue
    firsts = [c['utility_curve'][0][0] for c in a + rnd if c['utility_curve']]
    if not firsts: continue
    worlds += 1
    t0 = max(firsts)
    grid = [t0 + 10 * k for k in range(int((T - t0) // 10) + 1)]
    ok = 0
    for t in grid:
        ma = st.median([at(c['utility_curve'], t) for c in a if at(c['utility_curve'], t) is not None] or [float('nan')])
        mr = st.median([at(c['utility_curve'], t) for c in rnd if at(c['utility_curve'], t) is not None] or [float('nan')])
        ok += ma < mr
    f = ok / len(grid)
    frac.append(f)
    below_all += ok == len(grid)
    ta, tr = med_t95(a), med_t95(rnd)
    tf = med_t95(ex.get('frontier', [])) if ex.get('frontier') else float('nan')
    inf = float('inf')
    if ta < inf and tr < inf: t95_r_n += 1; t95_ok_r += ta <= 0.6 * tr; t95_same_r += ta == tr
    if ta < inf and tf < inf: t95_f_n += 1; t95_ok_f += ta <= tf
    rows.append((w, f, ta, tr, tf))
print(f"worlds: {worlds}; active's median U_m below random's at every t after the first target: {below_all} "
      f"({100*below_all/max(worlds,1):.0f} %); share of grid times where it is below: median {st.median(frac):.2f}, "
      f"range {min(frac):.2f}-{max(frac):.2f}")
print(f"t95 (worlds where both medians reach 95 %): active <= 0.6 x random on {t95_ok_r}/{t95_r_n} (equal on {t95_same_r}); active <= frontier on {t95_ok_f}/{t95_f_n}")
fmt = lambda v: 'never' if v == float('inf') else ('-' if v != v else f"{v:.0f}")
if '-v' in sys.argv:
    for w, f, ta, tr, tf in rows:
        print(f"  {w:22s} below {f:.2f}  t95 active {fmt(ta)} random {fmt(tr)} frontier {fmt(tf)}")
