"""Fig. 14 over a suite, from a `cogmap bench --explorer active,random[,frontier]`
report: per world, the median over seeds of U_m(t) for active and random
exploration, compared after the first target, and the median time to 95 %
coverage.

U_m(t) is compared on two axes:
- the paper's: t counts exploring trajectories (U_m after the t-th target
  selection, the report's `utility_curve` entries in order), for t = 1 (the
  selection after the first target's trip) up to the fewest selections any
  of the world's runs made. At t = 0 both explorers have the same map and
  counters, so the same U_m.
- simulated time: a 10 s grid, U_m(t) being each run's value after its last
  selection at or before t; from the latest first selection of any run of
  the two explorers (`first`) and from the latest second one (`second`: the
  first target's trip over in every run; until then every run still holds
  the value of its first selection, the same for both explorers).

Usage: python3 fig14.py REPORT.json [-v]"""
import collections
import json
import statistics as st
import sys

r = json.load(open(sys.argv[1]))
T = r['duration_s']
runs = collections.defaultdict(lambda: collections.defaultdict(list))
for x in r['runs']:
    runs[x['world']][x['explorer']].append(x['report'])


def at(curve, t):
    v = None
    for tt, u in curve:
        if tt <= t:
            v = u
        else:
            break
    return v


def med_t95(reps):
    v = [x['time_to_coverage']['95'] if x['time_to_coverage']['95'] is not None else float('inf') for x in reps]
    return st.median(v)


def share_by_time(a, rnd, start):
    """Share of 10 s grid times from `start` on where active's median is below."""
    grid = [start + 10 * k for k in range(int((T - start) // 10) + 1)]
    ok = 0
    for t in grid:
        va = [at(c['utility_curve'], t) for c in a]
        vr = [at(c['utility_curve'], t) for c in rnd]
        ma = st.median([v for v in va if v is not None] or [float('nan')])
        mr = st.median([v for v in vr if v is not None] or [float('nan')])
        ok += ma < mr
    return ok / len(grid)


def share_by_selection(a, rnd):
    """Share of trajectory counts t >= 1 where active's median is below."""
    n = min(len(c['utility_curve']) for c in a + rnd)
    if n < 2:
        return None
    ok = sum(st.median(c['utility_curve'][i][1] for c in a) < st.median(c['utility_curve'][i][1] for c in rnd)
             for i in range(1, n))
    return ok / (n - 1)


shares = {'selection': [], 'first': [], 'second': []}
t95_ok_r = t95_ok_f = t95_r_n = t95_f_n = t95_same_r = 0
rows = []
for w, ex in sorted(runs.items()):
    a, rnd = ex.get('active', []), ex.get('random', [])
    if not a or not rnd or any(not c['utility_curve'] for c in a + rnd):
        continue
    row = {'selection': share_by_selection(a, rnd),
           'first': share_by_time(a, rnd, max(c['utility_curve'][0][0] for c in a + rnd))}
    seconds = [c['utility_curve'][1][0] for c in a + rnd if len(c['utility_curve']) > 1]
    row['second'] = share_by_time(a, rnd, max(seconds)) if len(seconds) == len(a + rnd) else None
    for k, v in row.items():
        if v is not None:
            shares[k].append(v)
    ta, tr = med_t95(a), med_t95(rnd)
    tf = med_t95(ex.get('frontier', [])) if ex.get('frontier') else float('nan')
    inf = float('inf')
    if ta < inf and tr < inf:
        t95_r_n += 1
        t95_ok_r += ta <= 0.6 * tr
        t95_same_r += ta == tr
    if ta < inf and tf < inf:
        t95_f_n += 1
        t95_ok_f += ta <= tf
    rows.append((w, row, ta, tr, tf))

names = {'selection': "by exploring trajectories (the paper's t)",
         'first': 'on the 10 s grid from the first selection',
         'second': 'on the 10 s grid from the end of the first target'}
for k, name in names.items():
    v = shares[k]
    if not v:
        continue
    every = sum(s == 1.0 for s in v)
    print(f"{name}: active's median U_m below random's at every t on {every} of {len(v)} worlds "
          f"({100 * every / len(v):.0f} %); share of the t where it is below: median {st.median(v):.2f}, "
          f"range {min(v):.2f}-{max(v):.2f}")
print(f"t95 (worlds where both medians reach 95 %): active <= 0.6 x random on {t95_ok_r}/{t95_r_n} "
      f"(equal on {t95_same_r}); active <= frontier on {t95_ok_f}/{t95_f_n}")
fmt = lambda v: 'never' if v == float('inf') else ('-' if v != v else f"{v:.0f}")
sh = lambda v: '  - ' if v is None else f"{v:.2f}"
if '-v' in sys.argv:
    print(f"  {'world':22s} {'traj':>5s} {'first':>5s} {'second':>6s}  t95 active / random / frontier")
    for w, row, ta, tr, tf in rows:
        print(f"  {w:22s} {sh(row['selection']):>5s} {sh(row['first']):>5s} {sh(row['second']):>6s}  "
              f"{fmt(ta)} / {fmt(tr)} / {fmt(tf)}")
