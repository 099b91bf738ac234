"""Prototype of the canal method (scipy), kept for the record: it measured the variants V1-V11 of
bench/README.md ("Vertebral regions"). Not the product (see algorithms/src/vertebra_anatomy.cpp).
Run: /usr/bin/python3 bench/vertebra_regions_proto.py '{"orphan":true,"c26":false,"tmode":"edt"}'  (needs python3-scipy,
python3-nibabel and the PLY surfaces of osteomap mesh in /tmp/sp/{c6,phm}; see run() at the end)."""
import sys, numpy as np, nibabel as nib
from scipy import ndimage as ndi
from scipy.spatial import cKDTree
sys.path.insert(0,'/tmp/sp/tools'); from plyio import *

def body_centroid(m, aff, sp):
    f=ndi.binary_fill_holes(m); e=ndi.distance_transform_edt(f, sampling=sp)
    for frac in [0.8,0.7,0.6,0.5]:
        core=e>=frac*e.max(); lab,n=ndi.label(core,structure=np.ones((3,3,3)))
        cnt=np.bincount(lab.ravel())[1:]; k=np.argmax(cnt)+1
        if cnt.max()>=0.5*cnt.sum(): break
    idx=np.argwhere(lab==k).mean(0); return nib.affines.apply_affine(aff,idx), e.max()

def method(mask, aff, centroid=None, beta=0.5, delta=0.5, P=None, verbose=True):
    P=P or {}
    sp=np.linalg.norm(aff[:3,:3],axis=0)
    idx=np.argwhere(mask); lo=idx.min(0)-2; hi=idx.max(0)+3
    lo=np.maximum(lo,0); hi=np.minimum(hi,mask.shape)
    m=mask[lo[0]:hi[0],lo[1]:hi[1],lo[2]:hi[2]].copy()
    A=aff.copy(); A[:3,3]=aff[:3,:3]@lo+aff[:3,3]
    cb,_=body_centroid(m,A,sp)
    if centroid is not None: cb=np.asarray(centroid)
    ijk=np.argwhere(m); W=nib.affines.apply_affine(A,ijk)
    cm=W.mean(0); ap=cm-cb; ap/=np.linalg.norm(ap)     # posterior direction
    Q=W-W.mean(0); Q=Q-np.outer(Q@ap,ap)
    ev,evec=np.linalg.eigh(Q.T@Q)   # ascending; evec[:,0] ~ ap (zero), pick among others
    cand=[evec[:,k] for k in range(3)]; cand.sort(key=lambda e: abs(e@ap))
    e1,e2=cand[0],cand[1]
    v1=np.var(Q@e1); v2=np.var(Q@e2)
    lr,si=(e1,e2) if v1>v2 else (e2,e1)
    si=np.cross(lr,ap); si/=np.linalg.norm(si)
    R=np.stack([lr,ap,si])   # rows: frame axes; frame coords = R (x - cb)
    # frame grid
    s=P.get('s',min(sp))
    F=(W-cb)@R.T; flo=F.min(0)-3*s; fhi=F.max(0)+3*s
    n=np.ceil((fhi-flo)/s).astype(int)+1
    gu,gv,gw=[flo[k]+s*np.arange(n[k]) for k in range(3)]
    G=np.stack(np.meshgrid(gu,gv,gw,indexing='ij'),-1).reshape(-1,3)
    Xw=G@R+cb; Ai=np.linalg.inv(A); ii=np.rint(nib.affines.apply_affine(Ai,Xw)).astype(int)
    ok=np.all((ii>=0)&(ii<m.shape),1); fm=np.zeros(len(G),bool)
    fm[ok]=m[ii[ok,0],ii[ok,1],ii[ok,2]]; fm=fm.reshape(n)
    # canal: per w-slice 2D holes
    holes=np.zeros_like(fm)
    for k in range(n[2]):
        sl=fm[:,:,k]
        if sl.any(): holes[:,:,k]=ndi.binary_fill_holes(sl)&~sl
    lab,nh=ndi.label(holes)
    best=None
    for c in range(1,nh+1):
        pts=np.argwhere(lab==c); ctr=flo+s*pts.mean(0)
        if ctr[1]<=0: continue
        vol=len(pts)
        if best is None or vol>best[0]: best=(vol,c,ctr)
    if best is None: 
        if verbose: print('no canal'); 
        return None
    H=lab==best[1]
    hp=np.argwhere(H); hf=flo+s*hp
    front=np.percentile(hf[:,1],P.get('front_pct',5)); wlo,whi=hf[:,2].min(),hf[:,2].max()
    foot=H.any(2)
    # ring thickness: radial rays from canal boundary in closed slices
    cc=hf.mean(0)
    runs=[]
    e2d={k:ndi.distance_transform_edt(fm[:,:,k])*s for k in np.unique(hp[:,2])}
    for k in np.unique(hp[:,2]):
        sl=fm[:,:,k]; hk=H[:,:,k]
        bd=np.argwhere(hk & ~ndi.binary_erosion(hk))
        for (i,j) in bd:
            p=flo[:2]+s*np.array([i,j]); d=p-cc[:2]; 
            if np.linalg.norm(d)<1e-9: continue
            d/=np.linalg.norm(d)
            if d[1] < -0.5: continue  # toward the body
            L=0; t=0; started=False; emax=0
            for st in range(1,400):
                q=p+d*st*s*0.5; qi=np.rint((q-flo[:2])/s).astype(int)
                if (qi<0).any() or qi[0]>=n[0] or qi[1]>=n[1]: break
                if sl[qi[0],qi[1]]: started=True; L=st*s*0.5; emax=max(emax,e2d[k][qi[0],qi[1]])
                elif started: break
            if started: runs.append(L if P.get('tmode','run')=='run' else 2*emax)
    t=np.median(runs)*P.get('tmul',1.0)
    # body by opening
    e=ndi.distance_transform_edt(m,sampling=sp)
    Rb=e[tuple(np.rint(nib.affines.apply_affine(Ai,cb)).astype(int))] if P.get('rb_local') else e.max()
    r=beta*Rb
    er=e>=r; op=(ndi.distance_transform_edt(~er,sampling=sp)<=r)&m
    labo,no=ndi.label(op,structure=np.ones((3,3,3)))
    ci=tuple(np.rint(nib.affines.apply_affine(Ai,cb)).astype(int))
    if labo[ci]==0:
        pts=np.argwhere(labo>0); k=np.argmin(np.linalg.norm(pts-np.array(ci),axis=1)); lc=labo[tuple(pts[k])]
    else: lc=labo[ci]
    body=labo==lc
    body=(ndi.distance_transform_edt(~body,sampling=sp)<=delta*r)&m
    Fv=(nib.affines.apply_affine(A,np.argwhere(m))-cb)@R.T
    bvox=body[m]
    if P.get('plane',True): bvox&=Fv[:,1]<=front
    if P.get('cplane'): bvox&=Fv[:,1]<=cc[1]
    # arch: 3D distance to prism footprint x [wlo,whi]
    fd=ndi.distance_transform_edt(~foot)*s
    fi=np.rint((Fv[:,:2]-flo[:2])/s).astype(int)
    d2=fd[np.clip(fi[:,0],0,n[0]-1),np.clip(fi[:,1],0,n[1]-1)]
    if P.get('si_iface'):
        bodyvol=np.zeros_like(m); bodyvol[m]=bvox
        nb=ndi.binary_dilation(bodyvol)&m&~bodyvol
        iw=Fv[nb[m],2]; q=P.get('ip',0)
        a,b=np.percentile(iw,[q,100-q]); wlo,whi=min(wlo,a),max(whi,b)
    if P.get('si_from_body'):
        bw=Fv[bvox,2]; wlo,whi=np.percentile(bw,[P.get('sip',2),100-P.get('sip',2)])
        info_si=(wlo,whi)
    dw=np.maximum(0,np.maximum(wlo-Fv[:,2],Fv[:,2]-whi))
    dpr=np.sqrt(d2**2+dw**2)
    cls=np.where(bvox,0,np.where(dpr<=t,1,2))
    if P.get('orphan',False):
        # residual components with no arch voxel are attached only to the body: body
        res=np.zeros_like(m); res[m]=cls>0
        arch=np.zeros_like(m); arch[m]=cls==1
        lr,nr=ndi.label(res,structure=np.ones((3,3,3)) if P.get('c26',True) else None)
        has=np.zeros(nr+1,bool); has[np.unique(lr[arch])]=True; has[0]=True
        orph=~has[lr] & res
        cls[orph[m]]=0
    info=dict(Rb=Rb,r=r,t=t,front=front,wlo=wlo,whi=whi,canal_vox=best[0],canal_ctr=cc,frame=R,cb=cb)
    if verbose: print({k:(np.round(v,2) if not isinstance(v,np.ndarray) else np.round(v,2).tolist()) for k,v in info.items()})
    Wm=nib.affines.apply_affine(A,np.argwhere(m))
    return Wm,cls,info

def surf_classes(Wm,cls,xyz):
    d,i=cKDTree(Wm).query(xyz); return cls[i]


# --- driver (was run_proto.py) ---
# import json
# P=json.loads(sys.argv[1]) if len(sys.argv)>1 else {}
# beta=P.pop('beta',0.5); delta=P.pop('delta',0.5)
# def ev(name,vert,reg,label,ply,mapping):
#     vm=nib.load(vert); v=np.rint(np.asanyarray(vm.dataobj)).astype(int)
#     xyz,f,_=read_ply(ply); va=vertex_areas(xyz,f)
#     out=method(v==label,vm.affine,beta=beta,delta=delta,P=P,verbose=False)
#     if out is None: print(name,'no canal'); return
#     Wm,cls,info=out; sc=surf_classes(Wm,cls,xyz)
#     ref=ref_from_volumes(vert,reg,label,xyz,mapping)
#     agr=va[sc==ref].sum()/va.sum()
#     print(f"{name}: agreement {agr*100:.1f}%  fractions {[round(va[sc==k].sum()/va.sum(),3) for k in range(3)]} ref {[round(va[ref==k].sum()/va.sum(),3) for k in range(3)]} Rb {info['Rb']:.1f} r {info['r']:.1f} t {info['t']:.1f}")
#     np.save(f'/tmp/sp/{name}_proto.npy',sc)
# D='/work/shared/data/tptbox_mri/'
# ev('C6',D+'sub-mri_seg-vert_label-6_msk.nii.gz',D+'sub-mri_seg-subreg_label-6_msk.nii.gz',6,'/tmp/sp/c6/C6.ply',{0:[49,50],1:[41],2:list(range(42,49))})
# ev('phL3','/tmp/sp/ph1/phantom_seg-vert_msk.nii.gz','/tmp/sp/ph1/phantom_seg-regions_msk.nii.gz',22,'/tmp/sp/phm/L3.ply',{0:[1],1:[2],2:[3]})
