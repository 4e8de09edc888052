"""A floating sheet pulled apart: its load before and after the tensile failure, and whether its intact bonds
still link the halves (docs/model.md, crack plane: breaks led by tension open none).

    python scripts/tension_split.py [--duration 3.0]

A 20 x 6 m sheet (l = 0.7 m; the default case's 0.3 m ice, sigma_t = 0.5 MPa) floats with its left edge held
and its right edge (0.5 m deep) pulled along x at 0.01 m/s; prints, every 0.13 s, the pull (the held edge's
reaction), the broken bonds, the pieces of more than 3 particles the intact bonds hold together and the rigid
pieces (analysis.cracks.rigid_pieces: intact triangles joined through intact bonds), then the intact bonds that
link the halves and their strains.
"""

from __future__ import annotations

import argparse

import numpy as np

import rmib
from rmib.analysis.cracks import rigid_pieces
from rmib.io.results import piece_sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args()
    sim = rmib.Simulation("default", device="cpu", overrides=[
        "mesh.width=20", "mesh.height=6", "mesh.origin=[0,0]", "mesh.spacing=0.7", "mesh.refine=[]", "load=[]",
        "contact.detection=none", 'hold=[{shape="edge", side="left", depth=0.5}, '
        '{shape="edge", side="right", depth=0.5, velocity=[0.01,0,0]}]'])
    X, bonds = sim.model.particle_X, sim.mesh.bonds
    right = X[:, 0] > 19.5
    print(f"sigma_t h w = {0.5e6 * 0.3 * 6.0 / 1e3:.0f} kN")
    while sim.state.time < args.duration:
        sim.step(2000)
        state = sim.state.bond_state.numpy()
        sizes = piece_sizes(len(X), bonds, state == 0)["particles"]
        print(f"t = {sim.state.time:5.2f} s  pull {-sim.region_force(right)[0] / 1e3:7.1f} kN  broken "
              f"{int((state != 0).sum()):3d}  pieces {int((sizes > 3).sum())}  rigid pieces "
              f"{rigid_pieces(sim.mesh, state)['rigid_piece_count'] + 1}")
    u = sim.displacements
    length = np.linalg.norm(X[bonds[:, 1]] - X[bonds[:, 0]], axis=1)
    strain = np.linalg.norm(X[bonds[:, 1]] + u[bonds[:, 1]] - X[bonds[:, 0]] - u[bonds[:, 0]], axis=1) / length - 1
    moved = u[:, 0] > 0.5 * u[right, 0].mean()  # the pulled half
    link = (state == 0) & (moved[bonds[:, 0]] != moved[bonds[:, 1]])
    print(f"pulled {1e3 * u[right, 0].mean():.1f} mm; {int(link.sum())} intact bonds link the halves, strains "
          f"{np.round(strain[link], 5).tolist()}, angles to x {np.round(np.degrees(np.arctan2(*np.abs((X[bonds[link, 1]] - X[bonds[link, 0]])[:, 1::-1].T))), 0).tolist()} deg")


if __name__ == "__main__":
    main()
