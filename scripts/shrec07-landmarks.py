#!/usr/bin/env python3
"""Sparse-landmark check of isocorr on the SHREC'07 watertight pairs (4 humans, 4 animals; not in
manifests/paper.csv; different connectivity, so only landmark ground truth). For each source landmark,
the matched base nearest it (Euclidean) gives a target base; the error is the edge-graph geodesic from
there to the true target landmark, in multiples of r, against the same with the left/right landmark swap
(a flip has the swapped error smaller). Needs numpy, scipy and ../shared/tools/evaluate.py (mesh reader).
Usage: scripts/shrec07-landmarks.py [MATCH OPTIONS, e.g. --starts 1]   (after cargo build --release)"""
import json, os, sys, subprocess, itertools, numpy as np
os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
sys.path.insert(0, '../shared/tools')
from evaluate import load_mesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
D=os.environ.get('ISOCORR_DATA', '../shared/data')+'/shrec07_watertight'
def graph(V,F):
    e=np.vstack([F[:,[0,1]],F[:,[1,2]],F[:,[2,0]]]); w=np.linalg.norm(V[e[:,0]]-V[e[:,1]],axis=1)
    n=len(V); return coo_matrix((np.r_[w,w],(np.r_[e[:,0],e[:,1]],np.r_[e[:,1],e[:,0]])),shape=(n,n)).tocsr()
def lms(k): return [int(l.split()[0]) for l in open(f'{D}/landmarks/{k}.vts') if l.strip()]
def sym(c):
    perm={}
    for l in open(f'{D}/landmarks/{c}.sym.info'):
        p=l.split()
        if len(p)==2: a,b=int(p[0]),int(p[1]); perm[a]=b; perm[b]=a
    return perm
rows=[]
for cls,ids in [(1,[1,2,3,4]),(20,[381,382,383,384])]:
    perm=sym(cls)
    for a,b in itertools.combinations(ids,2):
        out=f'/tmp/isocorr-shrec07-{a}-{b}.json'
        r=subprocess.run(['target/release/isocorr','match',f'{D}/{a}.off',f'{D}/{b}.off','--out',out,'-q']+sys.argv[1:],capture_output=True,text=True)
        if r.returncode: print(a,b,'failed',r.stderr[-300:]); continue
        j=json.load(open(out))
        Vs,Fs=load_mesh(f'{D}/{a}.off'); Vt,Ft=load_mesh(f'{D}/{b}.off')
        m=np.array(j['maps'][j['result_map']])
        ls,lt=lms(a),lms(b)
        # nearest matched source base (Euclidean) to each source landmark -> its target
        tgt=[m[np.argmin(np.linalg.norm(Vs[m[:,0]]-Vs[s],axis=1)),1] for s in ls]
        G=dijkstra(graph(Vt,Ft),indices=np.array(tgt))
        diam=j['target']['diameter']; r_=j['radius']
        direct=np.array([G[k,lt[k]] for k in range(len(ls))])/diam/r_
        swapped=np.array([G[k,lt[perm.get(k,k)]] for k in range(len(ls))])/diam/r_
        v=j['confidence']['verdict']
        rows.append((a,b,direct.mean(),swapped.mean(),v))
        print(f'{a}->{b}: landmark error {direct.mean():.2f} r (vs mirrored landmarks {swapped.mean():.2f} r)  {"FLIP?" if swapped.mean()<direct.mean() else "ok"}  verdict {v}', flush=True)
