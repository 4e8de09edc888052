"""Water form drag on the ice's exposed vertical faces: the outline and the faces of open cracks.

A particle's cell takes the pressure drag of the frontal area its faces show the flow,
F = -1/2 rho_w C_f d |w| w sum_faces L max(w^.n, 0), with w the particle's horizontal velocity relative
to the current, d its submerged depth, L a face's length and n its outward normal. Trailing faces take
none: the wake's suction is in C_f ~ 1, so a piece moving face-on feels 1/2 rho_w C_f d L |w| w, as
physics.md section 6 has it. The frontal (projected) length adds up over faces, so a crack's zig-zag of
cell faces drags as the straight face it spans (docs/design.md: why not physics.md's per-face |v_n| v_n).

The faces are those of the barycentric cells (SheetMesh.cell_faces), stored in the reference frame and
turned with the particle's intact neighbourhood (its least-squares rotation about z), so a broken piece
that spins keeps its faces' directions. A broken bond's faces open with the gap: weight stretch / h from 0
(pressed shut) to 1 at release (pulled apart by h), where they stay.

The law is a part of the environment force (forces.environment), evaluated in the integrator's pass.
"""

from __future__ import annotations

import warp as wp

from ..sim.model import BOND_INTACT, BOND_RELEASED, Model

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})

INTACT = wp.constant(BOND_INTACT)
RELEASED = wp.constant(BOND_RELEASED)


@wp.func
def frontal_length(face: wp.vec3, direction: wp.vec3):
    """L max(w^.n, 0) of a face vector L n: the length it shows a flow coming from `direction` (unit) [m]."""
    return wp.max(wp.dot(direction, face), 0.0)


@wp.func
def turn(face: wp.vec3, c: float, s: float):
    """The face vector turned about z by the angle of (cosine c, sine s)."""
    return wp.vec3(c * face[0] - s * face[1], s * face[0] + c * face[1], 0.0)


@wp.func
def crack_opening(stretch: float, thickness: float, state: int):
    """How far a broken bond's faces are open to the water [-]: 0 pressed shut, 1 once released."""
    if state == RELEASED:
        return 1.0
    return wp.clamp(stretch / thickness, 0.0, 1.0)


@wp.struct
class Faces:
    """The cells' faces and what opens them: the Environment's part for the form drag (one struct field)."""

    neighbor_offsets: wp.array(dtype=wp.int32)
    neighbor_index: wp.array(dtype=wp.int32)
    neighbor_bond: wp.array(dtype=wp.int32)
    neighbor_rest: wp.array(dtype=wp.vec3)
    neighbor_face: wp.array(dtype=wp.vec3)
    neighbor_outline: wp.array(dtype=wp.vec3)
    particle_on_outline: wp.array(dtype=wp.int32)
    bond_rest_length: wp.array(dtype=float)
    pressure: float  # 1/2 rho_w C_f [kg/m^3]; 0: no form drag


@wp.func
def form_drag_force(i: int, faces: Faces, w: wp.vec3, depth: float, thickness: float,
                    particle_u: wp.array(dtype=wp.vec3), bond_state: wp.array(dtype=wp.int32)):
    """Form drag on particle i's exposed faces [N] at relative horizontal velocity w and submerged depth."""
    start, end = faces.neighbor_offsets[i], faces.neighbor_offsets[i + 1]
    exposed = faces.particle_on_outline[i]
    if exposed == 0:  # an interior particle has faces only where a bond failed
        for e in range(start, end):
            if bond_state[faces.neighbor_bond[e]] != INTACT:
                exposed = 1
    if exposed == 0 or depth <= 0.0 or wp.dot(w, w) == 0.0:
        return wp.vec3(0.0)
    u_i = particle_u[i]
    # Rotation about z of the intact neighbourhood: angle of sum R x d against sum R . d (rest R, current d).
    c = float(0.0)
    s = float(0.0)
    for e in range(start, end):
        if bond_state[faces.neighbor_bond[e]] == INTACT:
            R = faces.neighbor_rest[e]
            d = R + particle_u[faces.neighbor_index[e]] - u_i
            c += R[0] * d[0] + R[1] * d[1]
            s += R[0] * d[1] - R[1] * d[0]
    norm = wp.sqrt(c * c + s * s)
    if norm > 0.0:
        c = c / norm
        s = s / norm
    else:  # no intact neighbour: the faces keep their reference directions
        c = 1.0
        s = 0.0
    speed = wp.length(w)
    direction = w / speed
    frontal = float(0.0)
    for e in range(start, end):
        frontal += frontal_length(turn(faces.neighbor_outline[e], c, s), direction)
        b = faces.neighbor_bond[e]
        state = bond_state[b]
        if state != INTACT:
            stretch = wp.length(faces.neighbor_rest[e] + particle_u[faces.neighbor_index[e]] - u_i) \
                - faces.bond_rest_length[b]
            frontal += crack_opening(stretch, thickness, state) * frontal_length(turn(faces.neighbor_face[e], c, s),
                                                                                 direction)
    return -(faces.pressure * depth * frontal * speed) * w


def faces_params(model: Model) -> Faces:
    """The Faces launch argument; pressure 0 (the kernels skip the faces) without water or with C_f = 0."""
    faces = Faces()
    faces.neighbor_offsets, faces.neighbor_index = model.neighbor_offsets, model.neighbor_index
    faces.neighbor_bond, faces.neighbor_rest = model.neighbor_bond, model.neighbor_rest
    faces.neighbor_face, faces.neighbor_outline = model.neighbor_face, model.neighbor_outline
    faces.particle_on_outline, faces.bond_rest_length = model.particle_on_outline, model.bond_rest_length
    on = model.water_enabled and model.bond_count > 0
    faces.pressure = 0.5 * model.water_density * model.form_drag if on else 0.0
    return faces
