"""Where the server's RSS goes: RSS after each start-up stage, and tracemalloc's top allocation sites (numpy
arrays are traced; native libraries' own memory is not: RSS - traced).  python tests/ui/measure_rss.py [--trace]   (NUMBA_CACHE_DIR=<empty dir> for a cold kernel cache)"""
import sys, time, gc
import psutil
P = psutil.Process()
def rss(): return P.memory_info().rss / 1e6
trace = "--trace" in sys.argv
if trace:
    import tracemalloc; tracemalloc.start(8)
stages = [("python", rss())]
ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
import numpy, mujoco, chekhov_app  # noqa
from chekhov_app.workbench import Workbench
from chekhov_app.ui import ExecutiveDriver, WorkbenchApp
stages.append(("imports", rss()))
wb = Workbench.from_scene(ROOT / "scenes" / "wam_table.toml", defer_restore=True, keep_learned=False)
stages.append(("Workbench.from_scene", rss()))
if trace: s_wb = tracemalloc.take_snapshot()
drv = ExecutiveDriver(wb)
stages.append(("ExecutiveDriver (MuJoCo plant)", rss()))
app = WorkbenchApp(wb, port=0, driver=drv).start()
app.set_loop(True); app.request_run(wb.scene.tasks[0].name); app.wait_idle(30)
time.sleep(5)
stages.append(("app started, task flying 5 s", rss()))
for name, v in stages: print(f"{name:34s} {v:7.0f} MB")
if trace:
    snap = tracemalloc.take_snapshot()
    cur, peak = tracemalloc.get_traced_memory()
    print(f"traced now {cur/1e6:.0f} MB (peak {peak/1e6:.0f})")
    for st in s_wb.statistics("filename")[:12]:
        print(f"  wb: {st.size/1e6:7.1f} MB {st.count:8d} {st.traceback[0].filename.split('chekhov_app/')[-1]}")
    print("by line after start:")
    for st in snap.statistics("lineno")[:15]:
        f = st.traceback[0]
        print(f"  {st.size/1e6:7.1f} MB {f.filename.split('site-packages/')[-1].split('chekhov_app/')[-1]}:{f.lineno}")
app.stop()
