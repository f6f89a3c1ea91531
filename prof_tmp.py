import time, numpy as np, unicycle
from unicycle.linearize import diff_state
from unicycle import _diffstep
n=4096; rng=np.random.default_rng(0)
b=unicycle.Batch(n,dt=0.01,threads=2,tilt_limit=(np.inf,np.inf))
f=rng.normal(0,1,(n,10))*[1,0.3,0.05,0.05,1,2,.5,.5,.5,1]
x0=b.assemble(None,f); u=rng.normal(0,1,(n,4)); s=diff_state(x0)
b2,_=_diffstep.batch_for(n,0.01,"pattern2",1,None)
print(b2.threads, b2.max_threads, b.threads, b.max_threads)
T={"step":[],"diff":[],"dstep":[]}
for r in range(30):
    b.reset(None,x0); a=time.perf_counter(); b.step(u); T["step"].append(time.perf_counter()-a)
    a=time.perf_counter(); b2._step_diff(s,u); T["diff"].append(time.perf_counter()-a)
    a=time.perf_counter(); _diffstep.step(s,u); T["dstep"].append(time.perf_counter()-a)
for k,v in T.items(): print(k, np.median(v)*1e3, "ms", np.min(v)*1e3)
T={"b2step":[],"assemble":[], "bstep":[]}
for r in range(30):
    b2.reset(None,x0); a=time.perf_counter(); b2.step(u); T["b2step"].append(time.perf_counter()-a)
    b.reset(None,x0); a=time.perf_counter(); b.step(u); T["bstep"].append(time.perf_counter()-a)
    a=time.perf_counter(); b2.assemble(None,f); T["assemble"].append(time.perf_counter()-a)
for k,v in T.items(): print(k, np.median(v)*1e3, "ms", np.min(v)*1e3)
