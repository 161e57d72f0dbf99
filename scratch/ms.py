from lin_keep import *
i=1; r1=rho1(rel[i])
for wid in (0.05,0.10,0.20,0.30):
    lo,hi=(1-wid)*r1.min(),(1+wid)*r1.max()
    best=None
    rng=np.random.default_rng(0)
    for trial in range(3):
        a0=None if trial==0 else rng.normal(size=20)*0.3
        a,res,tt=optimise(rel[i],1,lo,hi,a0=a0)
        p,dv=sim(rel[i],1,a); r=np.linalg.norm(p,axis=1)*KM
        tot=np.linalg.norm(dv,axis=1).sum()*VMS
        ok=r.min()>=lo and r.max()<=hi
        print(f"band +-{wid:.0%} trial {trial}: {tot:.3e} m/s held={ok} {res.success}")
