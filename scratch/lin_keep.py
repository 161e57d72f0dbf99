import sys, time
import jax; jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np, jaxff
from scipy.optimize import minimize
S=jaxff.SUN_EARTH_THESIS; MU=S.mu; KM=S.length_km; VMS=KM/S.time_s*1e3
orb=jaxff.correct_halo(MU, jnp.array([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]), 1.53, fix="z")
ch=jaxff.Chief.from_orbit(orb)
fm=jaxff.floquet_modes(ch)
d=jaxff.design_formation(ch, jaxff.inclined_square(1/KM, np.radians(102.5)))
rel=np.asarray(d.state0)-np.asarray(ch.state0)
T=float(ch.period)
try:
    Phi=np.load('/tmp/keep/phi.npy')
except Exception:
    from jaxff._propagate import _rk8_fixed
    def traj(x0): return _rk8_fixed(jaxff.cr3bp_rhs, x0, 0.0, T/1600, 1600, MU, save=True)[::4]
    Phi=np.asarray(jax.jacfwd(traj)(ch.state0)); np.save('/tmp/keep/phi.npy',Phi)
NS=400; M=Phi[NS]; wu=np.asarray(fm.unstable_left)
NP=10
def rho1(x0):
    return np.linalg.norm((Phi@x0)[:,:3],axis=1)*KM

def sim(x0, b, a, optics=False, ustab=True, nper=NP):
    """linear: burns at phases s_m=m*NS/b; a: (nper*b,2). returns pos (nper*NS+1,3), dvs (nper*b,3)"""
    step=NS//b
    x=x0.copy(); pos=[]; dvs=[]
    k=0
    for p in range(nper):
        for m in range(b):
            s=m*step
            Pi=Phi[s]; 
            if optics:
                # OPTICs from arriving position, at period start only (b=1)
                Ptrans = Phi[s+NS] @ np.linalg.inv(Pi) if s+NS<=NS else None
                Mr = M  # b==1, s==0
                v = np.linalg.solve(Mr[:3,3:], x[:3]-Mr[:3,:3]@x[:3])
                dv = v - x[3:]
            else:
                w = wu@np.linalg.inv(Pi); wv=w[3:]
                dv = np.zeros(3)
                if ustab: dv = -(w@x)/(wv@wv)*wv
                # null space basis of wv
                _,_,vt=np.linalg.svd(wv[None]); N=vt[1:].T
                dv = dv + N@a[k]
            x=x.copy(); x[3:]+=dv; dvs.append(dv); k+=1
            seg = Phi[s:s+step+1]@np.linalg.inv(Pi)@x
            pos.append(seg[:-1,:3]); x=seg[-1]
    pos.append(x[None,:3])
    return np.concatenate(pos), np.array(dvs)

def report(name, pos, dvs, lo, hi):
    r=np.linalg.norm(pos,axis=1)*KM
    per=r[:-1].reshape(NP,NS)
    dvt=np.linalg.norm(dvs,axis=1).sum()*VMS
    ok = (r.min()>=lo-1e-12) and (r.max()<=hi+1e-12)
    print(f"  {name}: dv_total {dvt:.3e} m/s; rho {r.min():.4f}-{r.max():.4f} km; held={ok}; last period {per[-1].min():.3f}/{per[-1].max():.3f}")
    return dvt

def optimise(x0, b, lo, hi, sub=4, margin=0.002, eps=1e-12, a0=None, maxiter=300):
    n=NP*b
    base,dv0=sim(x0,b,np.zeros((n,2)))
    cols=[]; dcols=[]
    for i in range(2*n):
        e=np.zeros(2*n); e[i]=1e-9
        p,dv=sim(x0,b,e.reshape(n,2)); cols.append((p-base)/1e-9); dcols.append((dv-dv0)/1e-9)
    J=np.stack(cols,-1)  # (ns,3,2n)
    Dj=np.stack(dcols,-1) # (n,3,2n)
    idx=np.arange(0,len(base),sub)
    Jb=J[idx]; Bb=base[idx]
    lo2=(lo*(1+margin)/KM)**2; hi2=(hi*(1-margin)/KM)**2
    sc=1/(1e-4/VMS)  # scale a to units of 1e-4 m/s
    def dvs(z): return dv0+Dj@(z/sc)
    def f(z):
        v=dvs(z); return np.sum(np.sqrt(np.sum(v*v,1)*sc*sc+eps))
    def fg(z):
        v=dvs(z)*sc; nr=np.sqrt(np.sum(v*v,1)+eps)
        return np.einsum('ki,kij->j', v/nr[:,None], Dj)  # d/dz of sum |v sc|, dv/dz=Dj/sc, times sc
    def c(z):
        p=Bb+Jb@(z/sc); r2=np.sum(p*p,1)
        return np.concatenate([(r2-lo2)/lo2,(hi2-r2)/lo2])
    def cj(z):
        p=Bb+Jb@(z/sc); g=2*np.einsum('si,sij->sj',p,Jb)/sc/lo2
        return np.concatenate([g,-g])
    z0=np.zeros(2*n) if a0 is None else a0
    t=time.time()
    res=minimize(f,z0,jac=fg,constraints=[{'type':'ineq','fun':c,'jac':cj}],method='SLSQP',options={'maxiter':maxiter,'ftol':1e-12})
    a=(res.x/sc).reshape(n,2)
    return a, res, time.time()-t

if __name__=="__main__":
    deps=[int(s) for s in sys.argv[1].split(',')] if len(sys.argv)>1 else [1]
    bs=[int(s) for s in sys.argv[2].split(',')] if len(sys.argv)>2 else [1,2,4]
    for i in deps:
        r1=rho1(rel[i]); lo,hi=0.95*r1.min(),1.05*r1.max()
        print(f"deputy {i+1}: one-period band {r1.min():.4f}-{r1.max():.4f} km, +5% band {lo:.4f}-{hi:.4f}; modal coords", np.round(fm.dual@rel[i]*KM,6))
        p,dv=sim(rel[i],1,None,optics=True); report("optics baseline",p,dv,lo,hi)
        for b in bs:
            n=NP*b
            p,dv=sim(rel[i],b,np.zeros((n,2))); report(f"b={b} unstable-only",p,dv,lo,hi)
            a,res,tt=optimise(rel[i],b,lo,hi)
            p,dv=sim(rel[i],b,a); print(f"  b={b} SLSQP {res.success} {res.message} nit={res.nit} {tt:.1f}s")
            report(f"b={b} optimised",p,dv,lo,hi)
            print("   per-burn |dv| m/s:", np.array2string(np.linalg.norm(dv,axis=1)*VMS, precision=2))
