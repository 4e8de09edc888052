"""Water and wind form drag on the ice's exposed vertical faces: the outline and the faces of open cracks.

A particle's cell takes the pressure drag of the frontal area its faces show the flow,
F = -1/2 rho_w C_f d |w| w sum_faces L max(w^.n, 0), with w the particle's horizontal velocity relative
to the current, d its submerged depth, L a face's length and n its outward normal. Trailing faces take
none: the wake's suction is in C_f ~ 1, so a piece moving face-on feels 1/2 rho_w C_f d L |w| w, as
physics.md section 6 has it. The frontal (projected) length adds up over faces, so a crack's zig-zag of
cell faces drags as the straight face it spans (docs/design.md: why not physics.md's per-face |v_n| v_n).

The faces are those of the barycentric cells (SheetMesh.cell_faces), stored in the reference frame and
turned with the particle's intact neighbourhood (its least-squares rotation about z), so a broken piece
that spins keeps its faces' directions. A failed bond's faces open with the gap: weight stretch / h from 0
(pressed shut) to 1 at release (pulled apart by h); a released bond's by the same gap, so pieces that close
up again shut their faces.

A face against another floe is sheltered: no water or wind reaches it. The contact candidates of the step
(forces.contacts) leave each particle the sum c of the horizontal normals towards the ice it touches or
nearly touches, each weighted by its cover 1 - clamp(gap/s, 0, 1) (State.particle_touch, capped at length 1;
s = min(h, the pair's rest gap)), and a face of unit normal n shows the flow (1 - max(n.c, 0)) of its
frontal length: a face squarely against the other floe none, one at right angles to the contact all.
So a jam of floes in a current, or broken pieces pushed ahead as a pile, drags on its exposed faces only,
not on every floe's leading face. A face against a structure is not sheltered: pushed off it, or held on it
by a current or wind, it is the face's trailing side, which takes no form drag anyway.

The wind drags the same faces above the water (Luepkes et al. 2012, Tsamados et al. 2014):
F = -1/2 rho_a c_fa f P(f)^2 |a| a sum_faces L max(a^.n, 0), with a = v - U_a the velocity relative to the
wind, f the face's height above the water and P(f) = ln(f/z0) / ln(10 m/z0) the log profile's speed at f
over the 10 m wind's that U_a is (0 for f <= z0). The ice resolves its floes, so no sheltering function:
every face leading into the wind takes it, as an isolated floe does.

The law is a part of the environment force (forces.environment), evaluated in the integrator's pass.
"""

from __future__ import annotations

import math

import warp as wp

from ..sim.model import BOND_INTACT, Model

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})

INTACT = wp.constant(BOND_INTACT)
WIND_REFERENCE_HEIGHT = 10.0  # [m]: the height of the wind U_a and of its drag coefficients (config.Wind)


def wind_profile(height: float, roughness: float) -> float:
    """The log wind profile's speed at `height` over the 10 m wind's [-]: ln(f/z0)/ln(10 m/z0), 0 below z0."""
    if height <= roughness:
        return 0.0
    return math.log(height / roughness) / math.log(WIND_REFERENCE_HEIGHT / roughness)


@wp.func
def frontal_length(face: wp.vec3, direction: wp.vec3):
    """L max(w^.n, 0) of a face vector L n: the length it shows a flow coming from `direction` (unit) [m]."""
    return wp.max(wp.dot(direction, face), 0.0)


@wp.func
def turn(face: wp.vec3, c: float, s: float):
    """The face vector turned about z by the angle of (cosine c, sine s)."""
    return wp.vec3(c * face[0] - s * face[1], s * face[0] + c * face[1], 0.0)


@wp.func
def crack_opening(stretch: float, thickness: float):
    """How far a failed bond's faces are open to the water [-]: 0 pressed shut, 1 pulled apart by h. A released
    bond's faces too: its pieces may close up again (pushed together, or a crack that shuts)."""
    return wp.clamp(stretch / thickness, 0.0, 1.0)


@wp.func
def sheltered(face: wp.vec3, touch: wp.vec2):
    """The part of a horizontal face vector L n that a touch c (|c| <= 1) leaves open: (1 - max(n.c, 0)) L n."""
    cover = face[0] * touch[0] + face[1] * touch[1]
    if cover <= 0.0:
        return face
    return (1.0 - cover / wp.sqrt(face[0] * face[0] + face[1] * face[1])) * face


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
    pressure: float  # 1/2 rho_w C_f [kg/m^3]; 0: no water form drag
    air_pressure: float  # 1/2 rho_a c_fa [kg/m^3]; 0: no wind form drag
    air_roughness: float  # z0 [m]
    air_profile_scale: float  # 1 / ln(10 m / z0)
    snow_thickness: float  # h_s [m]: stands above the freeboard in the wind


@wp.func
def has_faces(i: int, faces: Faces, bond_state: wp.array(dtype=wp.int32)):
    """Whether particle i shows a face: on the outline, or beside a failed bond."""
    if faces.particle_on_outline[i] != 0:
        return True
    for e in range(faces.neighbor_offsets[i], faces.neighbor_offsets[i + 1]):
        if bond_state[faces.neighbor_bond[e]] != INTACT:
            return True
    return False


@wp.func
def neighbourhood_turn(i: int, faces: Faces, particle_u: wp.array(dtype=wp.vec3),
                       bond_state: wp.array(dtype=wp.int32)):
    """(cos, sin) of the intact neighbourhood's rotation about z: the angle of sum R x d against sum R . d
    (rest R, current d); no turn without an intact neighbour."""
    u_i = particle_u[i]
    c = float(0.0)
    s = float(0.0)
    for e in range(faces.neighbor_offsets[i], faces.neighbor_offsets[i + 1]):
        if bond_state[faces.neighbor_bond[e]] == INTACT:
            R = faces.neighbor_rest[e]
            d = R + particle_u[faces.neighbor_index[e]] - u_i
            c += R[0] * d[0] + R[1] * d[1]
            s += R[0] * d[1] - R[1] * d[0]
    norm = wp.sqrt(c * c + s * s)
    if norm > 0.0:
        return wp.vec2(c / norm, s / norm)
    return wp.vec2(1.0, 0.0)


@wp.func
def touch_of(i: int, particle_touch: wp.array(dtype=wp.vec3)):
    """Particle i's touch direction, capped at length 1 (zero without contacts, or with the array empty)."""
    if particle_touch.shape[0] == 0:
        return wp.vec2(0.0)
    c = wp.vec2(particle_touch[i][0], particle_touch[i][1])
    return c / wp.max(wp.length(c), 1.0)


@wp.func
def frontal_length_of_faces(i: int, faces: Faces, direction: wp.vec3, turned: wp.vec2, thickness: float,
                            particle_u: wp.array(dtype=wp.vec3), bond_state: wp.array(dtype=wp.int32),
                            particle_touch: wp.array(dtype=wp.vec3)):
    """The length particle i's faces (outline, failed bonds' by their opening; those against a floe it touches
    sheltered) show a flow from `direction` [m]."""
    c, s = turned[0], turned[1]
    u_i = particle_u[i]
    touch = touch_of(i, particle_touch)
    frontal = float(0.0)
    for e in range(faces.neighbor_offsets[i], faces.neighbor_offsets[i + 1]):
        frontal += frontal_length(sheltered(turn(faces.neighbor_outline[e], c, s), touch), direction)
        b = faces.neighbor_bond[e]
        if bond_state[b] != INTACT:
            stretch = wp.length(faces.neighbor_rest[e] + particle_u[faces.neighbor_index[e]] - u_i) \
                - faces.bond_rest_length[b]
            face = sheltered(turn(faces.neighbor_face[e], c, s), touch)
            frontal += crack_opening(stretch, thickness) * frontal_length(face, direction)
    return frontal


@wp.func
def form_drag_force(i: int, faces: Faces, w: wp.vec3, depth: float, a: wp.vec3, height: float, thickness: float,
                    particle_u: wp.array(dtype=wp.vec3), bond_state: wp.array(dtype=wp.int32),
                    particle_touch: wp.array(dtype=wp.vec3)):
    """Form drag on particle i's exposed faces [N]: the water's on their submerged depth at horizontal velocity
    w relative to the current, the wind's on their height above the water at a relative to the wind."""
    water = faces.pressure > 0.0 and depth > 0.0 and wp.dot(w, w) > 0.0
    air = faces.air_pressure > 0.0 and height > faces.air_roughness and wp.dot(a, a) > 0.0
    f = wp.vec3(0.0)
    if not (water or air):
        return f
    if not has_faces(i, faces, bond_state):  # an interior particle has faces only where a bond failed
        return f
    turned = neighbourhood_turn(i, faces, particle_u, bond_state)
    if water:
        speed = wp.length(w)
        frontal = frontal_length_of_faces(i, faces, w / speed, turned, thickness, particle_u, bond_state, particle_touch)
        f -= (faces.pressure * depth * frontal * speed) * w
    if air:
        profile = wp.log(height / faces.air_roughness) * faces.air_profile_scale
        speed = wp.length(a)
        frontal = frontal_length_of_faces(i, faces, a / speed, turned, thickness, particle_u, bond_state, particle_touch)
        f -= (faces.air_pressure * height * profile * profile * frontal * speed) * a
    return f


def form_drag_active(model: Model) -> bool:
    """Whether the model's faces take form drag (of water or wind): then the contacts record their touches."""
    faces = faces_params(model)
    return faces.pressure > 0.0 or faces.air_pressure > 0.0


def faces_params(model: Model) -> Faces:
    """The Faces launch argument; a pressure 0 (the kernels skip its part) without water or wind, or with its
    coefficient 0."""
    faces = Faces()
    faces.neighbor_offsets, faces.neighbor_index = model.neighbor_offsets, model.neighbor_index
    faces.neighbor_bond, faces.neighbor_rest = model.neighbor_bond, model.neighbor_rest
    faces.neighbor_face, faces.neighbor_outline = model.neighbor_face, model.neighbor_outline
    faces.particle_on_outline, faces.bond_rest_length = model.particle_on_outline, model.bond_rest_length
    on = model.water_enabled and model.bond_count > 0
    faces.pressure = 0.5 * model.water_density * model.form_drag if on else 0.0
    faces.air_pressure = model.air_form_drag if model.bond_count > 0 else 0.0
    faces.air_roughness = model.air_roughness
    faces.air_profile_scale = 1.0 / math.log(WIND_REFERENCE_HEIGHT / model.air_roughness)
    faces.snow_thickness = model.snow_thickness
    return faces
