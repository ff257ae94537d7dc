"""The daemon's memory over a long simulated run: starts `cogmap run` on the
simulator in fast (paused) time, samples its resident set (VmRSS, Linux
/proc) and the simulated time of its latest log line every few wall
seconds, stops it with SIGINT once the simulated time passes --hours, and
prints one row per sample. The daemon keeps no evaluation curves (those are
`cogmap sim`'s report), so this is the memory a robot's host would see.

  python3 tests/scripts/daemon_memory.py target/release/cogmap --hours 24 [--world lab] [--seed 1]
"""
import argparse, json, os, re, signal, subprocess, sys, tempfile, time

ap = argparse.ArgumentParser()
ap.add_argument("cogmap")
ap.add_argument("--hours", type=float, default=24.0)
ap.add_argument("--world", default="lab")
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--every", type=float, default=2.0, help="wall seconds between samples")
a = ap.parse_args()

with tempfile.TemporaryDirectory() as d:
    cfg = os.path.join(d, "run.toml")
    with open(cfg, "w") as f:
        f.write(f'[sim]\nreal_time = false\nworld = "{a.world}"\nseed = {a.seed}\n'
                f'[state]\ndir = "{os.path.join(d, "state")}"\n[log]\nformat = "json"\nfilter = "info"\n')
    log = open(os.path.join(d, "log"), "w+")
    p = subprocess.Popen([a.cogmap, "run", "--config", cfg], stdout=subprocess.DEVNULL, stderr=log)
    rows, t_sim = [], 0.0
    try:
        while p.poll() is None and t_sim < a.hours * 3600:
            time.sleep(a.every)
            with open(f"/proc/{p.pid}/status") as s:
                rss_kb = int(re.search(r"VmRSS:\s+(\d+)", s.read()).group(1))
            log.flush()
            with open(log.name) as lf:
                tail = lf.read()[-4000:]
            ts = re.findall(r'"timestamp":"t=([0-9.]+)s"', tail)
            t_sim = float(ts[-1]) if ts else t_sim
            rows.append((t_sim, rss_kb))
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
        code = p.wait(timeout=60)
    print(f"cogmap run, {a.world} seed {a.seed}: exit {code}")
    print("| simulated h | VmRSS MB |\n|---|---|")
    for t, kb in rows:
        print(f"| {t / 3600:.1f} | {kb / 1024:.2f} |")
    if code != 0:
        sys.exit(1)
