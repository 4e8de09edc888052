"""Model (fixed for a run) and State (changes every step), split by lifetime.

Every array lives on the simulation device; shapes use n = particle_count, b = bond_count.
Bond integrity lives in State because it changes during the run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

BOND_INTACT = 0
BOND_BROKEN = 1  # record kept: compression + friction
BOND_RELEASED = 2  # record deleted

MODEL_CALIBRATED = 0
MODEL_THESIS = 1

# A symmetric 3x3 tensor as its 6 distinct components (xx, xy, xz, yy, yz, zz): two thirds of a
# mat33's memory traffic in the bending-stress passes.
sym6 = wp.types.vector(length=6, dtype=float)
SYM6_INDEX = ((0, 1, 2), (1, 3, 4), (2, 4, 5))
"Row/column -> sym6 component (for host code: `v[..., SYM6_INDEX]` gives the (..., 3, 3) matrix)."


@dataclass
class Model:
    device: str
    particle_count: int
    bond_count: int

    # Host copies (float64) that never go to the device.
    particle_X: np.ndarray
    "Reference positions [m], shape (n, 3), float64 (host only: bond math uses rest vectors)."

    particle_z0: wp.array
    "Reference height of each particle [m], shape (n,), float32 (within a thickness of the water line: z is small)."
    particle_mass: wp.array
    "Particle mass m_i = (rho_i h_i + rho_s h_s) A_i [kg] (ice and snow), shape (n,)."
    particle_inv_inertia: wp.array
    "1 / (mass_scale * m_i) [1/kg], shape (n,); 0 for nothing (all particles move)."
    particle_area: wp.array
    "Particle area A_i [m^2], shape (n,)."
    particle_bend_k: wp.array
    "Bending (tangent-plane) spring k_s,i [N/m], shape (n,)."
    particle_bend_c: wp.array
    "Bending dashpot c_s,i [N s/m], shape (n,)."
    particle_moment_scale: wp.array
    "3 k_s,i / h^2 [N/m^3]: moment virial V_i = scale * sum_j w_ij p_ij p_ij^T (failure stress), shape (n,)."

    neighbor_offsets: wp.array
    "CSR offsets over each particle's bonded neighbours, shape (n+1,)."
    neighbor_index: wp.array
    "Neighbour particle id per CSR entry, shape (2b,)."
    neighbor_bond: wp.array
    "Bond id per CSR entry, shape (2b,)."
    neighbor_rest: wp.array
    "Rest vector X_j - X_i of each CSR entry [m], shape (2b,) vec3 (contiguous for the normal kernel)."
    neighbor_stress_weight: wp.array
    "Weight alpha_ij of each CSR entry in particle i's moment virial (calibration.stencil_weights) [-], shape (2b,); empty: all 1 (bond.stencil_weights = false, uncalibrated or thesis runs)."
    neighbor_face: wp.array
    "Face its failure exposes, of each CSR entry: cell-face length x normal out of particle i, reference frame [m], shape (2b,) vec3."
    neighbor_outline: wp.array
    "Outline half-face of each CSR entry (boundary bonds; zero inside): length x outward normal [m], shape (2b,) vec3."
    particle_on_outline: wp.array
    "1 where the particle lies on the mesh outline (it has outline faces from the start), shape (n,)."
    ring_offsets: wp.array
    "CSR offsets over each particle's LMN triangles (thesis normals), shape (n+1,)."
    ring_triangles: wp.array
    "Triangle ids of each LMN, shape (3t,)."
    triangles: wp.array
    "Triangle vertex ids, shape (t, 3) flattened to (3t,)."

    bond_i: wp.array
    "First particle of each bond, shape (b,)."
    bond_j: wp.array
    "Second particle of each bond, shape (b,)."
    bond_rest: wp.array
    "Rest vector R_b = X_j - X_i [m], shape (b,) vec3."
    bond_rest_length: wp.array
    "Rest length L0 [m], shape (b,)."
    bond_k: wp.array
    "Axial stiffness k_b (calibrated) or k_n (thesis) [N/m], shape (b,)."
    bond_c: wp.array
    "Axial dashpot c_b [N s/m], shape (b,)."
    particle_crush_factor: wp.array
    "Local crushing-strength factor of each particle [-] (ice.strength_variation.crushing: it scales the structures' crushing cap), shape (n,); shape (0,) otherwise."
    bond_strength: wp.array
    "Local strength factor of each bond [-] (ice.strength_variation: it scales the tensile and flexural limits, or the thesis' delta0), shape (b,); shape (0,) for uniform ice (the kernels then read nothing)."
    bond_flexural_scale: wp.array
    "Each bond's flexural limit over the sheet's sigma_f c_F [-]: the outline bonds' factor over c_F (bond.edge_flexural_factor; Calibration.edge_flexural_factor), 1 inside, shape (b,); shape (0,): every bond sigma_f c_F."
    bond_tip_strength: wp.array
    "Each bond's strength at a crack's tip over its strength elsewhere, phi_b = min(1, K_IC / K_lat(l_b)) [-] (ice.fracture_toughness; sim.toughness), shape (b,); shape (0,): the lattice's own toughness."
    triangle_bonds: wp.array
    "Bond ids of each triangle's edges, shape (t, 3) flattened to (3t,) (forces.bonds.at_crack_tip); shape (0,) without ice.fracture_toughness."

    # Held particles and external loads.
    particle_fix: wp.array
    "Bit mask of prescribed velocity components (1=x, 2=y, 4=z), shape (n,)."
    particle_fix_velocity: wp.array
    "Prescribed velocity at full ramp [m/s], shape (n,) vec3."
    particle_fix_ramp: wp.array
    "Ramp time of the prescribed velocity [s], shape (n,)."
    particle_load_share: wp.array
    "Share of its load group's force carried by the particle [-], shape (n,)."
    particle_load_group: wp.array
    "Load group id or -1, shape (n,)."
    load_force: wp.array
    "Full force of each load group [N], shape (groups,) vec3."
    load_ramp: wp.array
    "Ramp time of each load group [s], shape (groups,)."
    load_rate: wp.array
    "Growth rate of each load group [N/s] (used when ramp < 0), shape (groups,) vec3."

    # Scalars (SI units).
    bond_model: int = MODEL_CALIBRATED
    thickness: float = 0.3
    "Reference thickness ice.thickness [m] (calibration, contact stiffnesses); per particle: particle_thickness."
    youngs_modulus: float = 1e9
    tensile_strength: float = 5e5
    flexural_strength: float = 5e5
    tensile_factor: float = 1.0
    flexural_factor: float = 1.0
    thesis_shear_k: float = 0.0
    thesis_delta0: float = 1.0
    breakable: bool = True
    crack_speed: float = 1.0
    "Fastest a crack runs with ice.fracture_toughness, the ice's Rayleigh wave speed c_R [m/s] (sim.toughness.rayleigh_speed): a crack's tip advances one bond per L0 / c_R."
    crack_plane_cos: float = 0.0
    "cos of bond.crack_plane_angle_deg: bonds closer than this to a crack plane's normal are cut with it; 0: no crack planes (bond.crack_plane = false)."
    bond_crack_slots: wp.array | None = None
    "Each bond's slot in its ends' CSR rows, slot_i | slot_j << 8, shape (b,) int32 (the bit a bending failure sets in State.particle_crack); shape (0,) without crack planes."
    bending_damped: bool = False
    "Any bending dashpot present (else the kernel skips reading it)."
    friction_ice_ice: float = 0.05
    gravity: float = 9.81
    viscous_damping: float = 0.0
    water_enabled: bool = True
    water_density: float = 1025.0
    water_level: float = 0.0
    drag_vertical: float = 1.0
    drag_skin: float = 0.0055
    form_drag: float = 1.0
    "Form-drag coefficient C_f of the exposed vertical faces [-] (forces.form_drag); 0 off."
    current: tuple = (0.0, 0.0)
    "Ocean current U_w [m/s] (x, y)."
    turning_angle: float = 0.0
    "Turning angle theta of the skin drag [rad] (water.turning_angle_deg)."
    coriolis: float = 0.0
    "Coriolis parameter f = 2 Omega sin(latitude) [1/s]; 0 without water.latitude_deg."
    wind: tuple = (0.0, 0.0)
    "Wind velocity U_a [m/s] (x, y)."
    air_drag: float = 0.0
    "rho_a C_a of the wind's drag [kg/m^3]; 0 without wind."
    air_form_drag: float = 0.0
    "1/2 rho_a c_fa of the wind's form drag on the faces' freeboard [kg/m^3] (forces.form_drag); 0 off or without wind."
    air_roughness: float = 3.27e-4
    "Roughness length z0 of the log wind profile that scales the 10 m wind to the freeboard [m]."
    snow_thickness: float = 0.0
    "Snow cover h_s [m]: in the particles' mass, and above the freeboard in the wind's form drag."
    wave_phase: wp.array | None = None
    "(k_x, k_y [1/m], omega [1/s], phase [rad]) of each incident wave, shape (c,) vec4 (forces.waves; empty in calm water)."
    wave_motion: wp.array | None = None
    "(A [m], A omega coth(k H) / k [m^2/s], A omega [m/s], 0) of each wave: its elevation and orbital velocity, shape (c,) vec4."
    wave_decay: wp.array | None = None
    "(alpha [1/m], s_0 [m]) of each wave: its amplitude's attenuation past the ice edge s_0, shape (c,) vec2."
    wave_ramp_time: float = 0.0
    "Time over which the waves grow from calm [s]."
    wave_omega_max: float = 0.0
    "Largest omega of the waves [1/s]: how long the stepping may hold their field (forces.waves.hold_steps)."
    initial_velocity: np.ndarray | tuple = (0.0, 0.0)
    "Horizontal velocity of the particles that are not held at the start [m/s], (2,) or per particle (n, 2) (ice.initial_velocity; 'free_drift' floe by floe)."
    heave_added_mass: float = 0.0
    "C_a: a particle in the water moves vertically with (1 + C_a) x its inertia (water.heave_added_mass)."
    heave_damping: np.ndarray | None = None
    "Heave dashpot c_h per particle [N s/m] (host copy); the device copy is particle_heave_c."
    particle_heave_c: wp.array | None = None
    particle_thickness: wp.array | None = None
    "Ice thickness h_i of each particle's floe [m], shape (n,) (`thickness` everywhere unless floes differ)."
    curved_rest: bool = False
    "The rest shape is curved (a sheet of varying thickness afloat: bonds with a height difference); the State then carries each stencil's rest plane."
    particle_contact_radius: wp.array | None = None
    "Contact radius r_p of each particle's sphero-disk (half its mean bond length) [m], shape (n,)."
    contact_radius_max: float = 0.0
    "Largest r_p [m] (sets the candidate search reach)."
    ice_contact_k: float = 0.0
    "Ice-ice contact normal stiffness k_n = pi/4 E/(2(1-nu^2)) h [N/m]."
    ice_crush_pressure: float = 0.0
    "Ice-ice crushing pressure p_ii [Pa] (contact.ice_ice_crushing_pressure); 0 = elastic contact."
    contact_damping_ratio: float = 0.0
    "Contact dashpot ratio zeta from the restitution e: -ln e / sqrt(pi^2 + ln^2 e) [-]."
    contact_law: int = 0
    "Ice-structure normal law: 0 linear, 1 Hertz."
    structures: object = None
    "Rigid structures (rmib.sim.structures.StructureModel): geometry and prescribed motion."
    info: dict = field(default_factory=dict)
    "Setup facts for the summary: calibration factors, mesh statistics, critical time step."


@dataclass
class State:
    particle_u: wp.array
    "Displacement from the reference position [m], shape (n,) vec3."
    particle_v: wp.array
    "Velocity [m/s], shape (n,) vec3 (half-step velocity of the leapfrog)."
    particle_f: wp.array
    "Total force of the last evaluation [N], shape (n,) vec3."
    particle_normal: wp.array
    "LMN normal a_i [-], shape (n,) vec3; zero where the particle has no bending spring."
    particle_normal_ok: wp.array
    "1 where particle i has a bending spring this step, shape (n,)."
    particle_moment: wp.array
    "Moment virial V_i (area x outer-fibre bending stress) [Pa m^2], shape (n,) sym6 (breakable runs only)."
    particle_stress: wp.array
    "One-ring area average of V/A: outer-fibre bending stress tensor [Pa], shape (n,) sym6 (breakable only)."
    bond_state: wp.array
    "0 intact, 1 broken (compression + friction), 2 released, shape (b,)."
    bond_slip: wp.array
    "Tangential spring of a broken bond [m], shape (b,) vec3."
    bond_break_time: wp.array
    "Simulated time at which the bond broke [s] (-1 intact), shape (b,)."
    clock: wp.array | None = None
    "Simulated time [s], shape (1,) float64: the time every kernel reads (see `time`; set both with `set_time`)."
    particle_active: wp.array | None = None
    "1 for ice, 0 for a particle crushed away against a structure (frozen, no bonds, no contact), shape (n,)."
    particle_touch: wp.array | None = None
    "Sum of the horizontal unit normals towards the ice particle i touches this step, shape (n,) vec3: written by the contacts, read by the form drag (a face pressed against another floe is sheltered); rewritten every step, empty without form drag."
    particle_crack: wp.array | None = None
    "Bonds of particle i that broke in bending this step with the crack plane at i, shape (n,) int32: bit k for the bond in slot k of i's CSR row (Model.bond_crack_slots); set by the bond pass, read by the crack-plane pass, cleared by the next step's opening; empty without crack planes."
    particle_normal_sign: wp.array | None = None
    "+1 where the body's rest upper side is on the +a_i side of the +z-oriented normal, -1 once the particle has turned past vertical, shape (n,) float (tracked step to step: what w0 is measured against); empty for a flat sheet."
    particle_rest_normal: wp.array | None = None
    "Rest normal a0_i of particle i's intact stencil (the plane its bonds' deviations are measured from), shape (n,) vec3; fitted by the first normal pass and refitted when a bond of the stencil fails; empty for a flat sheet."
    particle_stencil_count: wp.array | None = None
    "Intact neighbours particle_rest_normal was fitted to, shape (n,) int32 (0 before the first fit); empty for a flat sheet."
    wave_held: wp.array | None = None
    "The wave field held at each particle between its sums (forces.waves.held_surface): rows 3i, 3i+1, 3i+2 = (eta, orbital velocity), their rates, (grad eta x, y, their rates), shape (3n,) vec4; empty in calm water."
    wave_held_time: wp.array | None = None
    "The time particle i's held wave field was summed at [s], shape (n,) float64 (-1e300 before the first sum); empty in calm water."
    structure_x: wp.array | None = None
    "Reference-point position of each structure [m], shape (s,) vec3."
    structure_v: wp.array | None = None
    "Velocity of each structure [m/s], shape (s,) vec3."
    structure_turn: wp.array | None = None
    "(Angle turned about z since the start [rad], yaw rate [rad/s], the angle's cosine, sine) of each structure, shape (s,) vec4."
    structure_q: wp.array | None = None
    "Displacement of a moving structure's reference point from its path point [m], shape (s,) vec3 (0: rigid)."
    structure_qdot: wp.array | None = None
    "Its velocity relative to the path point [m/s], shape (s,) vec3."
    structure_yaw: wp.array | None = None
    "(Yaw psi [rad], yaw rate [rad/s]) of a yawing structure beyond its path's heading, shape (s,) vec2 (0: it keeps the path's)."
    structure_f: wp.array | None = None
    "Ice load on each structure this step [N], shape (s,) vec3."
    structure_m: wp.array | None = None
    "Moment of the ice load about each structure's moment reference [N m], shape (s,) vec3."
    structure_f_sum: wp.array | None = None
    "Sum of structure_f over the steps since the recorder last read it [N], shape (s,) vec3."
    structure_m_sum: wp.array | None = None
    "Sum of structure_m over the same steps [N m], shape (s,) vec3."
    structure_f_peak: wp.array | None = None
    "Largest |component| of the per-step load since the last read [N], shape (s,) vec3."
    panel_f: wp.array | None = None
    "Ice load on each panel of the structures this step [N], shape (P,) vec3 (the step's opening clears it)."
    panel_fn: wp.array | None = None
    "Sum of the normal forces of each panel's contacts this step [N], shape (P,)."
    panel_f_sum: wp.array | None = None
    "Sum of panel_f over the steps since the recorder last read it [N], shape (P,) vec3."
    panel_fn_sum: wp.array | None = None
    "Sum of panel_fn over the same steps [N], shape (P,)."
    panel_fn_peak: wp.array | None = None
    "Largest panel_fn of a step since the last read [N], shape (P,)."
    structure_contact_slip: wp.array | None = None
    "Tangential spring of each (particle, structure) contact [m], shape (n*s,) vec3."
    structure_contact_crush: wp.array | None = None
    "Crushed depth of each (particle, structure) contact [m], shape (n*s,)."
    structure_contact_rate: wp.array | None = None
    "Low-passed indentation speed of each (particle, structure) contact [m/s] (contact.crushing_rate; -1: apart), shape (n*s,)."
    time: float = 0.0
    "Host mirror of `clock` [s] (bitwise equal: both advance by the same float64 t + dt each step)."
    step: int = 0
    "Steps taken (host only)."

    def set_time(self, t: float) -> None:
        """Set the simulated time on the host and the device (assigning `time` alone would not reach the kernels)."""
        self.time = float(t)
        if self.clock is not None:
            self.clock.fill_(self.time)

    def clone(self) -> "State":
        return State(**{k: (wp.clone(v) if isinstance(v, wp.array) else v) for k, v in self.__dict__.items()})

    def numpy(self) -> dict:
        out = {k: v.numpy() for k, v in self.__dict__.items() if isinstance(v, wp.array)}
        out["time"], out["step"] = self.time, self.step
        return out

    def sha256(self) -> str:
        """sha256 over every state array, by name: two runs end in bitwise the same state iff it is equal."""
        import hashlib

        arrays = sorted(((k, v) for k, v in self.numpy().items() if isinstance(v, np.ndarray)), key=lambda kv: kv[0])
        return hashlib.sha256(b"".join(np.ascontiguousarray(v).tobytes() for _, v in arrays)).hexdigest()
