"""How well defined the crack planes' normals are: at every plane a case opens, the ratio |l2|/|l1| of the
trigger particle's two in-plane principal bending stresses (near 1: near isotropic, the normal ill-defined).

    python scripts/crack_plane_anisotropy.py CASE T_END     # e.g. sphere_bow 3.0; default 6.6

Runs the case's quick variant (the default case as it is, from 5.8 s, just before its first failure) step by
step to T_END s and prints the ratio's 10/50/90 % quantiles and the share above 0.8 (docs/model.md).
"""
import sys, time
import numpy as np
import rmib
from rmib.config import load_case
from rmib.sim.model import SYM6_INDEX

case, t_end = sys.argv[1], float(sys.argv[2])
sim = rmib.Simulation(load_case(case, quick=case != "default"), device="cpu")
if case == "default":
    sim.step(int(5.8 / sim.dt))
ratios, where = [], []
t0 = time.time()
while sim.state.time < t_end:
    sim.step(1)
    pc = sim.state.particle_crack.numpy()
    hit = np.flatnonzero(pc)
    if hit.size:
        S = sim.state.particle_stress.numpy()[hit][:, SYM6_INDEX]
        a = sim.state.particle_normal.numpy()[hit]
        for s3, n in zip(S, a):
            if n @ n == 0.0:
                continue
            P = np.eye(3) - np.outer(n, n) / (n @ n)
            lam = np.linalg.eigvalsh(P @ s3 @ P)
            lam = lam[np.argsort(-np.abs(lam))][:2]
            ratios.append(abs(lam[1]) / abs(lam[0]))
        where += [(sim.state.time, *sim.model.particle_X[h, :2]) for h in hit]
r = np.array(ratios)
print(case, "planes", r.size, "ratio quantiles 10/50/90 %", np.round(np.quantile(r, [0.1, 0.5, 0.9]), 2) if r.size else None,
      "share > 0.8:", round(float((r > 0.8).mean()), 2) if r.size else None, f"{time.time()-t0:.0f} s")
