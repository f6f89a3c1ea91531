import time, numpy as np, unicycle
from unicycle.linearize import diff_state
n=4096; rng=np.random.default_rng(0)
b=unicycle.Batch(n,dt=0.01,threads=2,tilt_limit=(np.inf,np.inf))
f=rng.normal(0,1,(n,10))*[1,0.3,0.05,0.05,1,2,.5,.5,.5,1]
x0=b.assemble(None,f); u=rng.normal(0,1,(n,4)); s=diff_state(x0)
b2=unicycle.Batch(n,dt=0.01,threads=2,tilt_limit=(np.inf,np.inf))
T={"step":[],"diff":[],"assemble":[]}
for r in range(15):
    b.reset(None,x0); a=time.perf_counter(); b.step(u); T["step"].append(time.perf_counter()-a)
    a=time.perf_counter(); b2._step_diff(s,u); T["diff"].append(time.perf_counter()-a)
    a=time.perf_counter(); b2.assemble(None,f); T["assemble"].append(time.perf_counter()-a)
for k,v in T.items(): print(k, np.median(v)*1e3, "ms")
print(np.array_equal(b2._step_diff(s,u)[0], diff_state(b.state)))
