"""The full load run (``test_load.run_load``) instrumented: a stack sampler every 5 ms (py-spy is not installed; the
sampler takes some of the GIL, so read its shares as relative), the plan calls timed by thread and caller, and the
Workbench lock's waits and holds where the executive driver takes it (its sim and replanner threads). Issue 16's
"where the time goes" in docs/reliability.md comes from two runs of this.

python tests/ui/measure_load_profile.py [--clients 20] [--seconds 60] [--out profile.txt]
"""
import argparse, collections, sys, threading, time, traceback
HERE = __import__("pathlib").Path(__file__).resolve().parent
sys.path.insert(0, str(HERE)); sys.path.insert(0, str(HERE.parents[1]))
import test_load as TL
from chekhov_app.workbench import Workbench
from chekhov_app.ui import ExecutiveDriver, WorkbenchApp

class TimedRLock:
    def __init__(self, inner):
        self._l = inner; self._depth = collections.defaultdict(int); self._t = {}
        self.wait = collections.Counter(); self.hold = collections.Counter(); self.maxhold = collections.Counter()
        self.holds = collections.defaultdict(list)
    def acquire(self, blocking=True, timeout=-1):
        t0 = time.perf_counter(); ok = self._l.acquire(blocking, timeout); t1 = time.perf_counter()
        if ok:
            me = threading.current_thread().name
            if blocking: self.wait[me] += t1 - t0
            if self._depth[threading.get_ident()] == 0: self._t[threading.get_ident()] = t1
            self._depth[threading.get_ident()] += 1
        return ok
    def release(self):
        i = threading.get_ident(); self._depth[i] -= 1
        if self._depth[i] == 0:
            h = time.perf_counter() - self._t[i]; me = threading.current_thread().name
            self.hold[me] += h; self.maxhold[me] = max(self.maxhold[me], h); self.holds[me].append(h)
        self._l.release()
    __enter__ = acquire
    def __exit__(self, *a): self.release()
    def _is_owned(self): return self._l._is_owned()

def sampler(stop, counts, period=0.005):
    me = threading.get_ident()
    names = {}
    while not stop.is_set():
        for t in threading.enumerate(): names[t.ident] = t.name
        for ident, fr in sys._current_frames().items():
            if ident == me: continue
            st = traceback.extract_stack(fr)
            own = [f for f in st if "chekhov_app" in f.filename or "viser" in f.filename or "threading.py" in f.filename]
            top = st[-1]
            key = (names.get(ident, "?"),)
            cs = [f"{f.filename.split('/')[-1]}:{f.name}:{f.lineno}" for f in st if "chekhov_app" in f.filename][-3:]
            counts[key + (" < ".join(reversed(cs)) or "-", f"{top.filename.split('/')[-1]}:{top.name}")] += 1
        time.sleep(period)

def main():
    ap = argparse.ArgumentParser(); ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=60); ap.add_argument("--out", default="load_profile.txt")
    ap.add_argument("--scene", default=str(HERE.parents[1] / "scenes" / "wam_table.toml"))
    a = ap.parse_args()
    wb = Workbench.from_scene(a.scene, defer_restore=True, keep_learned=False)
    lock = TimedRLock(wb.lock)
    live = wb._live if hasattr(wb, "_live") else None
    # swap the one lock everywhere it is referenced
    import gc
    for o in gc.get_referrers(wb.lock):
        if isinstance(o, dict):
            for k, v in list(o.items()):
                if v is lock._l: o[k] = lock
    app = TL.serve(wb)
    app.driver._world_lock = lock
    import psutil; rss0 = psutil.Process().memory_info().rss / 1e6
    counts = collections.Counter(); stop = threading.Event()
    # time wb.plan_route / plan calls by thread
    calls = collections.defaultdict(list)
    for meth in ("plan_route", "plan"):
        f = getattr(wb, meth)
        def wrap(*args, _f=f, _m=meth, **kw):
            t0 = time.perf_counter()
            try: return _f(*args, **kw)
            finally:
                fr = sys._getframe(1); who = []
                while fr is not None and len(who) < 3:
                    if fr.f_code.co_filename.endswith(("executive.py", "ladder.py")): who.append(fr.f_code.co_name)
                    fr = fr.f_back
                calls[(threading.current_thread().name, _m, "<".join(who))].append(time.perf_counter() - t0)
        setattr(wb, meth, wrap)
    lock.wait.clear(); lock.hold.clear(); lock.maxhold.clear(); lock.holds.clear()
    th = threading.Thread(target=sampler, args=(stop, counts), daemon=True); th.start()
    t0 = time.perf_counter()
    try:
        res = TL.run_load(app, clients=a.clients, duration_s=a.seconds, probe_every_s=2.5)
    finally:
        stop.set(); app.stop()
    T = time.perf_counter() - t0
    rss1 = psutil.Process().memory_info().rss / 1e6
    import numpy as np
    with open(a.out, "w") as out:
        p = lambda *x: print(*x, file=out)
        p("summary:", res.summary()); [p(l) for l in res.targets()]
        p(f"rss after load {rss0:.0f} MB at serve, {rss1:.0f} after; wall {T:.1f}s")
        p("\nlock wait / hold (s) per thread:")
        for k in sorted(set(lock.wait) | set(lock.hold)):
            h = np.array(lock.holds[k] or [0])
            p(f"  {k:28s} wait {lock.wait[k]:7.2f} hold {lock.hold[k]:7.2f} n {len(h)} p50 {np.median(h)*1e3:.1f} p95 {np.percentile(h,95)*1e3:.1f} max {h.max()*1e3:.0f} ms")
        p("\nplan calls:")
        for k, v in sorted(calls.items()):
            v = np.array(v); p(f"  {k}: n {len(v)} sum {v.sum():.2f}s p50 {np.median(v)*1e3:.0f} p95 {np.percentile(v,95)*1e3:.0f} max {v.max()*1e3:.0f} ms")
        p("\nreplan stats:", app.driver.replan_stats())
        tot = collections.Counter()
        for (thr, *_), n in counts.items(): tot[thr] += n
        p("\nsamples per thread:", tot.most_common())
        p("\ntop stacks:")
        for (thr, cs, top), n in counts.most_common(70):
            p(f"  {n:6d} {thr:22s} {top:30s} {cs}")
    print(open(a.out).read()[:3000])
    TL.check_after_load(app, res, min_probes=max(2, int(a.seconds / 4)))

main()
