"""Typed, frozen case configuration, parsed once at the edge (CLI / API) and passed down as objects.

A case is a TOML file (or a shipped preset) with the sections below; every field states its unit.
Errors are reported as one line naming the key, the value and what is allowed (`CaseError`).
"""

from __future__ import annotations

import copy
import difflib
import json
import math
import re
import tomllib
import typing
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

from .ice_properties import TEMPERATURE_RANGE, brine_volume, flexural_strength

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class CaseError(ValueError):
    """Bad case input: the message is one line naming the key, the value and what is allowed."""


class _Section(BaseModel):
    # No infinities or NaNs anywhere in a case: an infinite time step or speed has no meaning and would run
    # on to NaNs (a bound such as gt=0 alone lets inf through).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True)


class StrengthVariation(_Section):
    """Spatial variation of the ice's strength ([ice.strength_variation]): a random field of strength factors,
    mean 1, sampled at each bond's midpoint; it scales the bond's tensile and flexural limits (the thesis
    model: its delta0). See sim.strength_field and docs/model.md."""

    cv: Annotated[float, Field(ge=0, le=1)]
    "Coefficient of variation of the local strength [-]; 0 = uniform ice."
    correlation_length: NonNegative
    "Distance at which the correlation of the field's Gaussian core falls to 1/e [m] (covariance exp(-r^2/l^2)); it makes the field, and so the sheet's strength, independent of the mesh. 0 = an independent draw per bond (the sheet's strength then falls as the mesh is refined: weakest link)."
    distribution: Literal["lognormal", "weibull"] = "lognormal"
    "One-point distribution of the factor, mean 1: 'lognormal' or 'weibull' (its modulus from cv)."
    seed: Annotated[int, Field(ge=0)] | None = None
    "Random seed of the field [-]; default mesh.seed (a sweep's repeats then draw a new mesh and a new field)."
    crushing: bool = False
    "Also scale the ice's crushing pressure against structures (contact.crushing_pressure, its cap per particle) by the field, read at each particle: crushing strength that varies along the ice the structure meets."


class ThicknessVariation(_Section):
    """Spatial variation of the ice's thickness within a sheet ([ice.thickness_variation]): a random field of
    thickness factors read at each particle, lognormal, scaled so the area-weighted mean thickness stays
    ice.thickness (or each floe's own). The sheet floats at each particle's own draft; its bonds take that
    curved rest shape as unstressed (docs/model.md). See sim.thickness_field."""

    cv: Annotated[float, Field(ge=0, le=1)]
    "Coefficient of variation of the local thickness [-]; 0 = level ice."
    correlation_length: Positive
    "Distance at which the correlation of the field's Gaussian core falls to 1/e [m] (covariance exp(-r^2/l^2)); it makes the field independent of the mesh (keep it above the mesh spacing)."
    seed: Annotated[int, Field(ge=0)] | None = None
    "Random seed of the field [-]; default mesh.seed. The thickness and strength fields draw from their own streams: they are independent."


class ThicknessMap(_Section):
    """A given thickness field ([ice.thickness_map]): points (x, y, h), e.g. a measured survey, linearly
    interpolated to the particles over their Delaunay triangulation (scipy). The file is read when the case is
    read and its points kept in the case, so a stored case (case.json, a restart) needs no file."""

    file: str | None = None
    "Text file of x, y, h rows [m] (comma- or space-separated, '#' comments, an optional header line); a relative path is taken from the case file's folder. Or give `points`."
    points: list[Vec3] | None = None
    "The points [[x, y, h], ...] [m] (from `file` when that is given): at least 3, not all on one line (a profile along a line: give it at two offsets)."
    outside: Literal["nearest", "error"] = "nearest"
    "A particle outside the points' convex hull: 'nearest' takes the nearest point's thickness, 'error' stops."

    @field_validator("file")
    @classmethod
    def _absolute(cls, value: str | None) -> str | None:
        return None if value is None else str(Path(value).expanduser().resolve())

    @model_validator(mode="before")
    @classmethod
    def _read_file(cls, data: Any) -> Any:
        """The file's rows become the points (once: a stored case has them and reads no file)."""
        if isinstance(data, dict) and data.get("points") is None and isinstance(data.get("file"), str):
            from .sim.thickness_field import read_thickness_map

            try:
                rows = read_thickness_map(str(Path(data["file"]).expanduser().resolve()))
            except ValueError as exc:
                raise ValueError(f"ice.thickness_map.file: {exc}") from None
            data = {**data, "points": [tuple(row) for row in rows.tolist()]}
        return data

    @model_validator(mode="after")
    def _points(self) -> "ThicknessMap":
        from .sim.thickness_field import check_map_points

        if self.points is None:
            raise ValueError("ice.thickness_map: give `file` (x, y, h rows) or `points` ([[x, y, h], ...])")
        check_map_points(self.points, "ice.thickness_map" + (f" (file '{self.file}')" if self.file else ".points"))
        return self


class Brine(_Section):
    """The ice's brine ([ice.brine]), from which its flexural strength follows (rmib.ice_properties: Timco &
    O'Brien 1994, sigma_f = 1.76 exp(-5.88 sqrt(nu_b)) MPa): the brine volume itself, or the bulk salinity and
    the temperature (Frankenstein & Garner 1967). It sets ice.flexural_strength; ice.tensile_strength stays
    as given."""

    volume: Annotated[float, Field(ge=0, lt=1)] | None = None
    "Brine volume fraction nu_b [-] (0.02-0.10 for first-year ice); or give salinity and temperature."
    salinity: Annotated[float, Field(gt=0, le=40)] | None = None
    "Bulk salinity S of the ice [ppt] (4-8 for first-year ice)."
    temperature: Annotated[float, Field(ge=TEMPERATURE_RANGE[0], le=TEMPERATURE_RANGE[1])] | None = None
    "Ice temperature T [degC], -22.9 to -0.5 (Frankenstein & Garner's range); for a sheet colder at the top, e.g. its mid-depth temperature."

    @model_validator(mode="after")
    def _one_way(self) -> "Brine":
        pair = (self.salinity is None, self.temperature is None)
        if self.volume is not None and pair != (True, True):
            raise ValueError("ice.brine: volume and salinity/temperature are both given; allowed: volume, or "
                             "salinity and temperature")
        if self.volume is None and pair != (False, False):
            raise ValueError("ice.brine: give volume, or salinity and temperature (both)")
        return self

    @property
    def brine_volume(self) -> float:
        """nu_b [-]: the given volume, or Frankenstein & Garner's of salinity and temperature."""
        return self.volume if self.volume is not None else brine_volume(self.salinity, self.temperature)


class Ice(_Section):
    thickness: Positive = 0.3
    "Ice thickness h [m]."
    density: Positive = 920.0
    "Ice density rho_i [kg/m^3]."
    youngs_modulus: Positive = 1.0e9
    "Young's modulus E [Pa]."
    poisson_ratio: Annotated[float, Field(gt=-1.0, lt=0.5)] = 0.33
    "Poisson ratio nu [-]. Pair springs on a 2D fabric give nu = 1/3 (see docs/model.md)."
    flexural_strength: Positive = 0.5e6
    "Flexural strength sigma_f [Pa] (set by [ice.brine] when that is given)."
    tensile_strength: Positive = 0.5e6
    "Tensile strength sigma_t [Pa]."
    fracture_toughness: Positive | None = None
    "Fracture toughness K_IC [Pa m^0.5] (sea ice 0.1-0.25e6, physics.md section 3.1): a bond ahead of a crack's tip breaks at phi = K_IC / K_lat(l) of its strength, so that cracks run at K_IC, not at the lattice's own 0.6-0.9e6 (docs/model.md 'Fracture toughness'); none: the lattice's own (calibrated bond model only)."
    snow_thickness: NonNegative = 0.0
    "Snow cover h_s on the ice [m]: its weight joins each particle's mass and lowers the ice in the water (less freeboard); it adds no stiffness or strength, and it stands above the freeboard in the wind's form drag."
    snow_density: Positive = 330.0
    "Snow density rho_s [kg/m^3] (dry snow on sea ice: 250-400)."
    initial_velocity: Vec2 | Literal["free_drift"] = (0.0, 0.0)
    "Horizontal velocity of the ice at the start [m/s] (held particles take their hold's), or 'free_drift': the steady drift under [wind] and water.current (the drags in balance, with Coriolis where water.latitude_deg is given)."
    strength_variation: StrengthVariation | None = None
    "Spatial variation of the strengths ([ice.strength_variation]); none by default: uniform ice."
    thickness_variation: ThicknessVariation | None = None
    "Spatial variation of the thickness within a sheet ([ice.thickness_variation]); none by default: level ice."
    thickness_map: ThicknessMap | None = None
    "A given thickness field ([ice.thickness_map]: points x, y, h, e.g. a survey), in place of ice.thickness at the particles (ice.thickness stays the reference of the calibration and the contact stiffness); ice.thickness_variation, if given too, multiplies it."
    brine: Brine | None = None
    "The ice's brine volume, or salinity and temperature ([ice.brine]), which set ice.flexural_strength (Timco & O'Brien 1994); none by default."

    def areal_mass(self, thickness=None):
        """Mass per area of the ice and its snow, rho_i h + rho_s h_s [kg/m^2] (h: ice.thickness, or given)."""
        h = self.thickness if thickness is None else thickness
        return self.density * h + self.snow_density * self.snow_thickness

    @model_validator(mode="after")
    def _strength_from_brine(self) -> "Ice":
        if self.brine is None:
            return self
        sigma = flexural_strength(self.brine.brine_volume)
        given = self.flexural_strength
        # A stored case (case.json, a checkpoint) carries the value derived here: the same, so it is accepted.
        if "flexural_strength" in self.model_fields_set and not math.isclose(given, sigma, rel_tol=1e-9):
            raise ValueError(f"ice.flexural_strength = {given:g} and ice.brine (sigma_f = {sigma:.6g} Pa) are both "
                             "given; allowed: one of them")
        return self.model_copy(update={"flexural_strength": sigma})


class Wave(_Section):
    """A regular incident wave (one component of water.waves): linear (Airy) theory, its elevation
    eta = A cos(k.x - omega t + phase) and its orbital velocity at the surface imposed on the water under
    the ice (forces.waves)."""

    amplitude: Positive
    "Amplitude A [m] (half the wave height)."
    period: Positive | None = None
    "Period T [s]; or give wavelength."
    wavelength: Positive | None = None
    "Wavelength lambda [m]; or give period (the dispersion relation gives the other)."
    direction_deg: float = 0.0
    "Direction the wave travels in [deg], counter-clockwise from +x."
    phase_deg: float = 0.0
    "Phase [deg] at x = 0, t = 0 (0: a crest there)."
    attenuation: NonNegative = 0.0
    "Amplitude attenuation rate alpha [1/m] into the ice: A e^(-alpha s), s the distance travelled past ice_edge along the wave's direction (the energy decays at 2 alpha); 0: no decay (the field as in open water)."
    ice_edge: float | None = None
    "Where the wave enters the ice, as the distance along its direction from x = 0 [m] (d.x at the edge, d the unit direction): the amplitude is A up to there and decays past it; default: the ice's most upwind point at the start."

    @model_validator(mode="after")
    def _one_length(self) -> "Wave":
        if (self.period is None) == (self.wavelength is None):
            raise ValueError(f"water.waves: give period or wavelength, one of them (got period = {self.period}, "
                             f"wavelength = {self.wavelength})")
        return self


class WaveSpectrum(_Section):
    """An irregular sea ([water.wave_spectrum]): a JONSWAP (or Pierson-Moskowitz) spectrum of significant
    height H_s and peak period T_p, laid out as regular components of random phase along one direction
    (forces.waves.spectrum_waves), superposed with water.waves."""

    kind: Literal["jonswap", "pierson_moskowitz"] = "jonswap"
    "Spectrum: JONSWAP, S = A_gamma S_PM gamma^r (DNV-RP-C205 3.5.5), or Pierson-Moskowitz (gamma = 1)."
    significant_height: Positive
    "Significant wave height H_s = 4 sqrt(m0) [m]."
    peak_period: Positive
    "Peak period T_p [s]."
    gamma: Annotated[float, Field(ge=1, le=7)] = 3.3
    "JONSWAP peak enhancement factor gamma [-] (1-7, DNV's range; 3.3 the North Sea mean; ignored by pierson_moskowitz)."
    direction_deg: float = 0.0
    "Mean direction the sea travels in [deg], counter-clockwise from +x."
    spreading: Annotated[float, Field(ge=1, le=40)] | None = None
    "Directional spreading: n of D(theta) ~ cos^n(theta - direction) over +-90 deg (DNV-RP-C205 3.5.8; 2-4 for wind seas, larger for swell), each component travelling in one direction drawn from D; none: long-crested, all along direction_deg."
    components: Annotated[int, Field(ge=1, le=200)] = 32
    "Number of regular components, at equal frequency steps over frequency_range [-]; the sea repeats after 2 pi / d_omega."
    frequency_range: tuple[Positive, Positive] = (0.5, 3.0)
    "Lowest and highest frequency of the components, as multiples of the peak frequency 2 pi / T_p [-]."
    seed: int = 0
    "Seed of the components' random phases."
    attenuation: NonNegative = 0.0
    "Amplitude attenuation rate alpha_p [1/m] into the ice at the peak frequency (as water.waves[].attenuation)."
    attenuation_exponent: Annotated[float, Field(ge=0, le=8)] = 0.0
    "n in alpha(omega) = alpha_p (omega / omega_p)^n [-]: short waves decay faster in ice (n ~ 2-4 in observations and models); 0: every component decays at alpha_p."
    ice_edge: float | None = None
    "Where the sea enters the ice, along its direction [m] (as water.waves[].ice_edge); default: the ice's most upwind point."

    @model_validator(mode="after")
    def _range(self) -> "WaveSpectrum":
        low, high = self.frequency_range
        if low >= high:
            raise ValueError(f"water.wave_spectrum.frequency_range = [{low:g}, {high:g}]: the lowest must be below "
                             f"the highest; allowed: 0 < low < high (multiples of the peak frequency)")
        return self


class Water(_Section):
    enabled: bool = True
    "Hydrostatic buoyancy and drag on (False: a dry sheet)."
    density: Positive = 1025.0
    "Water density rho_w [kg/m^3] (sea water)."
    level: float = 0.0
    "Water line z_w [m]."
    vertical_drag: NonNegative = 1.0
    "Vertical form-drag coefficient C_dz [-]."
    skin_drag: NonNegative = 0.0055
    "Horizontal ice-ocean skin-drag coefficient C_w [-]."
    form_drag: NonNegative = 1.0
    "Form-drag coefficient C_f [-] of the exposed vertical faces (outline, open cracks): -1/2 rho_w C_f d L (w.n)^2 n on each face leading into the flow; 0 turns it off."
    heave_damping_ratio: NonNegative = 0.2
    "Heave dashpot damping ratio zeta_h [-] (stands in for wave radiation)."
    heave_added_mass: Annotated[float, Field(ge=0, le=5)] = 0.0
    "Added-mass coefficient C_a of the ice's vertical motion [-]: a particle in the water heaves as if C_a x its mass of water moved with it, and the waves' vertical acceleration drives that water (physics.md section 4: a flexing sheet's is frequency-dependent, rho_w/q per area; C_a = 0-1 for a sensitivity study); the heave dashpot keeps its damping ratio; 0: none."
    current: Vec2 = (0.0, 0.0)
    "Ocean current U_w [m/s] (x, y): the skin drag acts on the ice's velocity relative to it."
    turning_angle_deg: Annotated[float, Field(ge=-45, le=45)] = 0.0
    "Turning angle theta of the skin drag [deg] (the Ekman layer's, McPhee: ~23 in the northern hemisphere, negative in the southern, with water.current the geostrophic flow below the boundary layer; 0: the drag opposes the relative velocity)."
    latitude_deg: Annotated[float, Field(ge=-90, le=90)] | None = None
    "Latitude phi [deg] of the Coriolis force -m f z x v on the ice, f = 2 Omega sin(phi); none by default: no Coriolis."
    waves: list[Wave] = []
    "Regular incident waves (linear, superposed): the water's surface and its orbital motion under the ice; none by default."
    wave_spectrum: WaveSpectrum | None = None
    "An irregular sea (JONSWAP or Pierson-Moskowitz), laid out as regular components beside water.waves; none by default."
    depth: Positive | None = None
    "Water depth H [m] for the waves' dispersion, omega^2 = g k tanh(k H); none: deep water, omega^2 = g k."
    wave_ramp_time: NonNegative | None = None
    "Time [s] over which the waves grow from calm, (1 - cos(pi t / t_r))/2; default: two periods of the longest regular wave or two peak periods of the spectrum, whichever is longer."


class Wind(_Section):
    """Wind over the ice: a quadratic air-ice drag rho_a C_a |U_a - v| (U_a - v) per unit area on the top, and
    the form drag of the faces' freeboard."""

    velocity: Vec2
    "Wind velocity U_a [m/s] (x, y), at the 10 m height the drag coefficient refers to."
    air_density: Positive = 1.3
    "Air density rho_a [kg/m^3]."
    drag: Positive = 1.5e-3
    "Air-ice drag coefficient C_a at 10 m [-] (1.2e-3 to 2.0e-3 over sea ice)."
    form_drag: NonNegative = 0.2
    "Form-drag coefficient c_fa [-] of the exposed faces' freeboard (outline, open cracks; Luepkes et al. 2012, Tsamados et al. 2014's 0.2): -1/2 rho_a c_fa f (ln(f/z0)/ln(10 m/z0))^2 L (a.n) |a| on each face leading into the wind, f its height above water, a = v - U_a; 0 turns it off."
    roughness: Annotated[float, Field(gt=0, lt=10)] = 3.27e-4
    "Roughness length z0 [m] of the log wind profile that brings the 10 m wind down to the freeboard (open water: CICE's 3.27e-4 m; below the 10 m reference height)."


class Band(_Section):
    """A band of finer mesh along a segment (a structure's path)."""

    kind: Literal["band"] = "band"
    "'band': a strip of half_width about the segment p0-p1."
    p0: Vec2
    "Band start point [m]."
    p1: Vec2
    "Band end point [m]."
    half_width: Positive
    "Half width of the band [m]."
    spacing: Positive
    "Target bond length inside the band [m]."


class Disk(_Section):
    """A disk of finer mesh (a loaded patch)."""

    kind: Literal["disk"] = "disk"
    "'disk': a circle of radius about center."
    center: Vec2
    "Disk centre [m]."
    radius: Positive
    "Disk radius [m]."
    spacing: Positive
    "Target bond length inside the disk [m]."


class FloeField(_Section):
    """A generated broken-ice field over the mesh's width x height rectangle (rmib.mesh.floes)."""

    concentration: Annotated[float, Field(gt=0, lt=1)]
    "Ice concentration: floe area over the field's area [-]."
    mean_diameter: Positive
    "Area-equivalent diameter sqrt(4 A / pi) of the mean floe [m]; sets the number of floes."
    relax: Annotated[int, Field(ge=0, le=50)] = 2
    "Lloyd iterations of the Voronoi seeds [-]: 0 = Poisson-Voronoi floes (broad size spread), more = rounder, more even floes."
    seed: Annotated[int, Field(ge=0)] = 0
    "Random seed of the floe layout [-]."
    min_gap: Positive | None = None
    "Smallest gap between neighbouring floes [m]; default 1.5 x mesh.spacing (closer boundary particles would touch)."
    thickness_cv: Annotated[float, Field(ge=0, le=1)] = 0.0
    "Spread of the floes' thicknesses: coefficient of variation of a lognormal with mean ice.thickness, one draw per floe from `seed` [-]; 0 = every floe ice.thickness."


class Mesh(_Section):
    width: Positive | None = 60.0
    "Width of a rectangular floe, or of a floe field, along x [m] (ignored when `polygon` or `floes` is given)."
    height: Positive | None = 60.0
    "Height of the rectangle along y [m]."
    origin: Vec2 = (0.0, 0.0)
    "Lower-left corner of the rectangle [m]."
    polygon: list[Vec2] | None = None
    "Floe outline as a list of [x, y] vertices [m]; replaces width/height."
    holes: list[list[Vec2]] = []
    "Holes inside the polygon, each a list of [x, y] vertices [m]."
    floes: list[list[Vec2]] = []
    "Broken ice: separate floes, each a list of [x, y] vertices [m], with no bond between floes; replaces width/height and polygon."
    floe_thickness: list[Positive] = []
    "Thickness of each floe of `floes`, in their order [m]; empty = every floe ice.thickness."
    floe_field: FloeField | None = None
    "Broken ice: a generated field of floes over the width x height rectangle ([mesh.floe_field])."
    spacing: Positive = 1.0
    "Target mean bond length [m]."
    refine: list[Annotated[Union[Band, Disk], Field(discriminator="kind")]] = []
    "Refined regions (bands or disks with their own spacing)."
    lloyd_iterations: Annotated[int, Field(ge=0, le=200)] = 20
    "Lloyd (CVT) smoothing iterations of interior nodes."
    min_angle: Annotated[float, Field(gt=0, le=34)] = 30.0
    "Minimum triangle angle for the quality CDT [deg]."
    seed: Annotated[int, Field(ge=0)] = 0
    "Mesh seed [-]: 0 = the deterministic mesh; N > 0 perturbs the interior nodes reproducibly before smoothing."


class Bond(_Section):
    model: Literal["calibrated", "thesis"] = "calibrated"
    "'calibrated' (plane-stress axial + LMN bending, fibre-strain failure) or 'thesis' (eqs. 1-3, |u| > delta0)."
    damping_ratio: NonNegative = 0.05
    "Axial bond dashpot damping ratio zeta_b [-]."
    bending_damping_ratio: NonNegative = 0.0
    "Bending dashpot damping ratio zeta_s [-]. Off by default: it acts on (v_j - v_i).a_i, which also damps rigid rotation."
    calibrate: bool = True
    "Compute the calibration factors on the actual mesh (cached). False: all factors 1."
    stencil_weights: bool = True
    "Weigh each particle's neighbours in its bending-stress reading so that every stencil reads the plate stress in uniform bending (fitted in the calibration; docs/model.md). False: the unweighted moment virial (the reading up to commit f85a459), whose stencils scatter (the worst reads 1.3-1.6 x the median in a uniform field)."
    edge_flexural_factor: bool = True
    "Give the outline bonds their own flexural factor, the median outline bond's reading of a free edge's bending stress along it (measured in the calibration, about 1.07 on Lloyd meshes; docs/model.md), floored at c_F. False: outline bonds share c_F with the interior, which breaks free edges bent along them at about 0.85 x sigma_f of their own stress."
    stiffness_factor: Positive | None = None
    "Override c_E (in-plane stiffness factor) [-]."
    bending_factor: Positive | None = None
    "Override c_B (bending stiffness factor) [-]."
    tensile_factor: Positive | None = None
    "Override c_T (tensile strain-concentration factor) [-]."
    flexural_factor: Positive | None = None
    "Override c_F (flexural strain-concentration factor) [-]; outline bonds keep their ratio to it (bond.edge_flexural_factor)."
    breakable: bool = True
    "Bonds can fail."
    crack_plane: bool = True
    "A bond that breaks in bending opens a crack plane at its more stressed end, normal to that particle's principal bending stress: the particle's other bonds across the plane on the broken bond's side break with it (docs/model.md). False: each bond breaks on its own reading alone (up to session 28), which under the waves' given curvature leaves the bonds at +-60 deg holding the sheet together as a hinge."
    crack_plane_angle_deg: Annotated[float, Field(ge=45.0, le=85.0)] = 70.0
    "Bonds of the particle at most this far off the crack plane's normal are cut by it [deg] (60 deg reaches a regular lattice's diagonals; the margin covers the irregular mesh)."
    thesis_delta0: Positive | None = None
    "Thesis model critical deformation delta0 [m]; default sigma_t * mean bond length / E."


class CrushingRate(_Section):
    """Rate-dependent crushing: the contact-pressure cap p_c times a factor of each contact's indentation speed
    (the ductile-brittle transition of ice in compression), piecewise linear in the table, constant past its
    ends. A factor that falls with the speed is a load that falls as the face runs faster into the ice: the
    negative damping behind frequency lock-in of compliant structures (docs/structures.md)."""

    speed: list[NonNegative]
    "Indentation speeds of the table [m/s], increasing (the speed of the face into the ice along the contact normal)."
    factor: list[Positive]
    "Factor on crushing_pressure at each speed [-] (1: the rate-independent cap)."
    filter_time: Positive = 0.02
    "Time constant of the low-pass filter on each contact's indentation speed [s]: much shorter than the structure's period, longer than a particle's contact oscillation (about 1e-3 s)."

    @model_validator(mode="after")
    def _table(self) -> "CrushingRate":
        if len(self.speed) < 2 or len(self.factor) != len(self.speed):
            raise ValueError(f"contact.crushing_rate: {len(self.speed)} speed(s) and {len(self.factor)} factor(s); "
                             "allowed: two or more speeds and one factor per speed")
        if any(b <= a for a, b in zip(self.speed, self.speed[1:])):
            raise ValueError(f"contact.crushing_rate.speed = {self.speed}: allowed: strictly increasing speeds [m/s]")
        return self


class Contact(_Section):
    ice_ice_friction: NonNegative = 0.05
    "Ice-ice Coulomb friction coefficient mu_ii [-] (broken bonds and general ice-ice contact)."
    ice_structure_friction: NonNegative = 0.25
    "Ice-structure Coulomb friction coefficient mu_is [-]."
    restitution: Annotated[float, Field(ge=0.01, le=1)] = 0.2
    "Normal coefficient of restitution e of every contact [-] (sets the dashpot ratio)."
    law: Literal["linear", "hertz"] = "linear"
    "Ice-structure normal law: 'linear' (k_n = pi/4 E* h) or 'hertz' (rounded rim, R = h/2, against the surface)."
    detection: Literal["grid", "brute", "delaunay", "none"] = "grid"
    "Ice-ice contact-candidate search: 'grid' (hash grid + skin), 'brute' (all pairs, tests), 'delaunay' (thesis' dynamic bonds), 'none'."
    skin: Positive | None = None
    "Candidate search skin [m]: pairs within r_i + r_j + skin are candidates; default h with detection = 'delaunay', else h/2 (at most h keeps released bonds safe)."
    delaunay_gate: Literal["known", "static", "range"] = "known"
    "Which violated facets make the Delaunay finder repair: 'known' = those whose flip makes a pair within reach that is neither a static bond, a current candidate nor a diagonal of the sheet's bonded quads; 'static' = not a static bond; 'range' = every one within reach (docs/dynamic-bonds.md)."
    overlap_updates: bool = False
    "Update stale candidates on the host while the device steps on with the old ones (Delaunay flip repairs, graph stepping with a device loop): an update starts at early_trigger, and the device waits only where the old candidates could miss a contact (docs/gpu.md)."
    early_trigger: Annotated[float, Field(gt=0, lt=1)] = 0.75
    "With overlap_updates: the fraction of the skin the check lets pass before an update starts; the rest is the margin the device steps in meanwhile [-]."
    check_missed: bool = False
    "At every output frame count ice-ice contacts the candidates missed, by brute force (O(n^2): checks only)."
    crushing_pressure: Positive | Literal["iso", "off"] = "iso"
    "Cap on ice-structure contact pressure over a particle's edge area h x 2 r_p [Pa]; 'iso' = ISO 19906 p_G from h and the structure width; 'off' = elastic."
    crushing_cr: Positive = 2.8e6
    "ISO 19906 ice-strength coefficient C_R [Pa] for crushing_pressure = 'iso' (2.8 MPa Arctic, 1.8 MPa Baltic)."
    ice_ice_crushing_pressure: Positive | Literal["off"] = "off"
    "Cap on ice-ice contact pressure (floes, pieces) over a pair's area h x min(r_i, r_j) [Pa] (half a particle's width: an edge particle touches about two of the other side's): past it the overlap is crushed (dissipated); 'off' = elastic contact."
    crushing_rate: CrushingRate | None = None
    "Rate-dependent crushing of the ice-structure contacts (a table of factors on crushing_pressure against the indentation speed); None: rate-independent."

    @model_validator(mode="after")
    def _rate_needs_a_cap(self) -> "Contact":
        if self.crushing_rate is not None and self.crushing_pressure == "off":
            raise ValueError("contact.crushing_rate: needs a crushing pressure to scale; allowed with "
                             "contact.crushing_pressure = 'iso' or a pressure [Pa], not 'off'")
        return self


AXES = ("along", "across", "vertical")


def _values(value) -> tuple:
    "A key's number or per-axis numbers as a tuple (none for None)."
    return () if value is None else tuple(value) if isinstance(value, (tuple, list)) else (value,)


class StructureDynamics(_Section):
    """A structure that moves under its ice load: a rigid body of mass m on springs and dashpots to its path
    point (a compliant offshore structure, a moored vessel), and/or driven by a ship's net thrust (the
    speed it makes in the ice is then a result). Its reference point is the path point plus q, which moves on
    the moving axes e_a of the structure's frame (along its heading, across it, vertical; the frame turns with
    a path's heading): m_a a_a = F_ice.e_a + T_net(u) - k_a q.e_a - c_a q'.e_a; with 'yaw' it also turns about
    the vertical through its reference point by psi beyond its path's heading:
    I psi'' = M_z - k_psi psi - c_psi psi' (docs/structures.md)."""

    axes: list[Literal["along", "across", "vertical", "yaw"]] = ["along"]
    "The frame axes on which the structure moves (along its heading, across it, vertical) and 'yaw' (it turns about the vertical through its reference point); the others follow its path rigidly."
    mass: Positive | tuple[NonNegative, NonNegative, NonNegative] | None = None
    "Mass of the moving body including its added mass [kg], one value or [along, across, vertical] (positive on the moving axes; the modal mass of a compliant structure's mode); needed when along, across or vertical move."
    stiffness: NonNegative | tuple[NonNegative, NonNegative, NonNegative] = 0.0
    "Spring to the path point [N/m], one value or per axis; 0: free (a ship under thrust). Natural frequency f_n = sqrt(k/m)/2 pi."
    damping_ratio: NonNegative | tuple[NonNegative, NonNegative, NonNegative] = 0.0
    "Structural damping as a fraction of critical, c = 2 zeta sqrt(k m), per axis with a spring [-]."
    bollard_pull: NonNegative = 0.0
    "A ship's bollard pull T_B [N]: net thrust along the heading T_net = T_B (1 - u/(3 v_ow) - 2/3 (u/v_ow)^2) at its speed u (Juva and Riska), the open-water resistance included; 0: no thrust."
    open_water_speed: Positive | None = None
    "The ship's open-water speed at that thrust v_ow [m/s] (T_net = 0 there); needed with bollard_pull."
    initial_velocity: float | Vec3 = 0.0
    "Velocity of the body relative to its path point at the start [m/s]: a number along the heading, or [along, across, vertical]."
    yaw_inertia: Positive | None = None
    "Moment of inertia about the vertical through the reference point, added inertia included [kg m^2]; needed with 'yaw' (the body turns about its reference point: put it at the centre of mass, or where the body is pinned: a turret)."
    yaw_stiffness: NonNegative = 0.0
    "Torsional spring to the path's heading k_psi [N m/rad]; 0: free to turn (a ship, a turret-moored vessel weathervaning)."
    yaw_damping_ratio: NonNegative = 0.0
    "Damping of the yaw as a fraction of critical, c_psi = 2 zeta sqrt(k_psi I) [-] (needs a yaw_stiffness)."
    yaw_damping: NonNegative = 0.0
    "Linear yaw damping of the water on the turning hull c_w [N m s/rad] (a manoeuvring model's -N_r); adds to the ratio's: c_psi = c_w + 2 zeta sqrt(k_psi I). Lets a free (spring-less) weathervaning hull settle."
    initial_yaw_deg: Annotated[float, Field(gt=-180.0, le=180.0)] = 0.0
    "Yaw relative to the path's heading at the start [deg] (positive: to the left, about +z): a vessel heading off the drift, the torsional spring's rest at 0."
    initial_yaw_rate: float = 0.0
    "Yaw rate relative to the path's heading at the start [rad/s] (positive: to the left, about +z)."

    def per_axis(self, key: str) -> Vec3:
        """`key` (mass, stiffness, damping_ratio, initial_velocity) as [along, across, vertical], 0 on the axes that
        do not move: a number is every moving axis' value (initial_velocity's: the along axis')."""
        value = getattr(self, key)
        if value is None:  # no mass: only the yaw moves
            value = 0.0
        if isinstance(value, (int, float)):
            value = (value, 0.0, 0.0) if key == "initial_velocity" else (value,) * 3
        return tuple(float(v) if a in self.axes else 0.0 for a, v in zip(AXES, value))

    @property
    def translates(self) -> bool:
        "Whether the reference point moves (along, across or vertical is among the axes)."
        return any(a in self.axes for a in AXES)

    @property
    def yaws(self) -> bool:
        "Whether the body turns under its load ('yaw' is among the axes)."
        return "yaw" in self.axes

    @model_validator(mode="after")
    def _consistent(self) -> "StructureDynamics":
        if not self.axes or len(set(self.axes)) != len(self.axes):
            raise ValueError(f"structure.dynamics.axes = {self.axes}: give each of {', '.join(AXES)} at most once, "
                             "at least one")
        for key in ("mass", "stiffness", "damping_ratio", "initial_velocity"):
            value = getattr(self, key)
            given = (value, 0.0, 0.0) if key == "initial_velocity" and isinstance(value, (int, float)) else value
            if given is None or isinstance(given, (int, float)):
                continue
            still = [a for a, v in zip(AXES, given) if v != 0.0 and a not in self.axes and key != "mass"]
            if still:
                raise ValueError(f"structure.dynamics.{key} = {value}: axis '{still[0]}' does not move "
                                 f"(axes = {self.axes}); allowed: 0 there, or add it to axes")
        if self.translates and self.mass is None:
            raise ValueError(f"structure.dynamics.mass: missing; axes = {self.axes} move the reference point and "
                             "need the body's mass with its added mass [kg]")
        self._check_yaw()
        massless = [a for a, m in zip(AXES, self.per_axis("mass")) if a in self.axes and m <= 0.0]
        if massless:
            raise ValueError(f"structure.dynamics.mass = {self.mass}: axis '{massless[0]}' moves (axes = {self.axes}) "
                             "and needs a positive mass [kg]")
        if not isinstance(self.damping_ratio, (int, float)):
            free = [a for a, k, z in zip(AXES, self.per_axis("stiffness"), self.damping_ratio) if z > 0.0 and k == 0.0]
            if free:
                raise ValueError(f"structure.dynamics.damping_ratio = {self.damping_ratio}: axis '{free[0]}' has no "
                                 "spring (stiffness 0), so no critical damping; allowed: 0 there")
        if self.bollard_pull > 0.0:
            if "along" not in self.axes:
                raise ValueError(f"structure.dynamics.bollard_pull = {self.bollard_pull}: the thrust drives the "
                                 f"'along' axis, which does not move (axes = {self.axes}); add 'along' to axes")
            if self.open_water_speed is None:
                raise ValueError(f"structure.dynamics.open_water_speed: missing; bollard_pull = {self.bollard_pull} N "
                                 "needs the ship's open-water speed [m/s] (where the net thrust is 0)")
        elif self.open_water_speed is not None:
            raise ValueError(f"structure.dynamics.open_water_speed = {self.open_water_speed}: only used with a "
                             "bollard_pull > 0")
        return self

    def _check_yaw(self) -> None:
        if not self.translates:
            given = [k for k in ("mass", "stiffness", "damping_ratio", "initial_velocity")
                     if any(v != 0.0 for v in _values(getattr(self, k)))]
            if given:
                raise ValueError(f"structure.dynamics.{given[0]} = {getattr(self, given[0])}: the reference point "
                                 f"does not move (axes = {self.axes}); allowed: leave it out (the yaw has its own "
                                 "yaw_* keys), or add along, across or vertical to axes")
        if self.yaws:
            if self.yaw_inertia is None:
                raise ValueError(f"structure.dynamics.yaw_inertia: missing; axes = {self.axes} turn the body about "
                                 "its reference point and need its moment of inertia there [kg m^2]")
        else:
            given = [k for k in ("yaw_inertia", "yaw_stiffness", "yaw_damping_ratio", "yaw_damping", "initial_yaw_deg",
                                "initial_yaw_rate")
                     if getattr(self, k) not in (None, 0.0)]
            if given:
                raise ValueError(f"structure.dynamics.{given[0]} = {getattr(self, given[0])}: the body does not "
                                 f"turn (axes = {self.axes}); allowed: leave it out, or add 'yaw' to axes")
        if self.yaw_damping_ratio > 0.0 and self.yaw_stiffness == 0.0:
            raise ValueError(f"structure.dynamics.yaw_damping_ratio = {self.yaw_damping_ratio}: the yaw has no "
                             "spring (yaw_stiffness 0), so no critical damping; allowed: 0, and a yaw_damping "
                             "[N m s/rad] for the water's damping of a free hull")


MAX_PANELS = 256
"Panels in a case at most (the contact kernel tests each contact against every box of its structure)."


def panel_names(panels: list) -> list[str]:
    """Each panel's label: its name, else panel0, panel1, ... by its place in the list."""
    return [p.name or f"panel{i}" for i, p in enumerate(panels)]


class _Box(_Section):
    """A box in a structure's frame with a name that labels CSV columns (a panel, a grid of them)."""

    name: str | None = None
    lo: Vec3
    "Lower corner of the box [m] in the structure's frame: x along its heading (forward), y across it (to its left), z up, about its reference point, moving and turning with it."
    hi: Vec3
    "Upper corner of the box [m], above lo in each axis. Let the box reach a little behind and in front of the surface: a contact counts where its contact point lies, on the ice's rim inside the face by the overlap."

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str | None) -> str | None:
        if value is not None and not re.fullmatch(r"[A-Za-z0-9_.\-]+", value):
            raise ValueError(f"name = '{value}': allowed letters, digits and _ . - (it names CSV columns)")
        return value

    @model_validator(mode="after")
    def _box(self) -> "_Box":
        for axis, a, b in zip("xyz", self.lo, self.hi):
            if not (math.isfinite(a) and math.isfinite(b) and b > a):
                key = "structure.panel_grid" if isinstance(self, PanelGrid) else (
                    f"structure.panels{'.' + self.name if self.name else ''}")
                raise ValueError(f"{key}: lo = {list(self.lo)}, "
                                 f"hi = {list(self.hi)}: {axis} from {a} to {b}; allowed: "
                                 f"finite, hi > lo in x, y and z")
        return self


class Panel(_Box):
    """A part of a structure's surface whose load is recorded on its own (a hull panel, a strip of a pier's
    face): the contacts whose contact points fall in the box, in the structure's frame."""

    name: str | None = None
    "Label in panels.csv and the summary (default: panel0, panel1, ... in order)."
    area: Positive | None = None
    "Area the pressure is taken over [m^2] (default: the area of the structure's surface inside the box, computed at the start; give the nominal contact area, width x ice thickness, for a pressure-area curve)."


class PanelGrid(_Box):
    """A grid of panels over a box in the structure's frame (a pressure map of a hull or a face): counts[0] x
    counts[1] x counts[2] boxes; the cells the surface does not pass through are left out."""

    name: str = "grid"
    "Prefix of the cells' labels: <name>_<i>_<j>_<k> by their index along x, y and z."
    counts: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]]
    "Cells along x, y and z [-] (1 along an axis: the grid's whole depth in it, e.g. through a face)."

    def cells(self) -> list[Panel]:
        """The grid's cells as panels (their area: the surface's inside each)."""
        lo, hi, n = [list(map(float, v)) for v in (self.lo, self.hi, self.counts)]
        step = [(b - a) / c for a, b, c in zip(lo, hi, n)]
        return [Panel(name=f"{self.name}_{i}_{j}_{k}",
                      lo=(lo[0] + i * step[0], lo[1] + j * step[1], lo[2] + k * step[2]),
                      hi=(lo[0] + (i + 1) * step[0], lo[1] + (j + 1) * step[1], lo[2] + (k + 1) * step[2]))
                for i in range(self.counts[0]) for j in range(self.counts[1]) for k in range(self.counts[2])]


class Structure(_Section):
    """A rigid structure with prescribed motion: an analytic sphere, a finite inclined plane, a vertical
    cylinder, an upward-breaking cone, a ship's wedge bow or any triangulated surface read from a file."""

    kind: Literal["sphere", "plane", "cylinder", "cone", "wedge_bow", "mesh"] = "sphere"
    "'sphere' (centre, radius), 'plane' (a finite rectangle: slope, width, lengths along the slope), 'cylinder' (vertical: centre, radius, lengths below and above the water line), 'cone' (vertical axis, upward-breaking: centre, water-line radius, slope, lengths along the slope), 'wedge_bow' (a ship's forebody: stem angle slope_deg, entrance_deg, beam width, draft length_below, freeboard length_above, parallel_length) or 'mesh' (the triangulated surface in `file`)."
    name: str | None = None
    "Label in loads and summaries (default: the kind, numbered when repeated)."
    center: Vec2 = (0.0, 0.0)
    "Initial horizontal position [m]: the sphere centre, the plane's waterline midpoint, or the cylinder's or cone's axis."
    center_z: float | None = None
    "Sphere centre height [m]; default: the lowest point 0.5 m below the water line (water.level + radius - 0.5). 'mesh' and 'wedge_bow': the height of the surface's z = 0 [m] (default: the water line)."
    radius: Positive = 25.0
    "Sphere or cylinder radius R, or the cone's radius at the water line [m]."
    heading_deg: float = 0.0
    "Direction of motion in the horizontal plane [deg from +x]; the plane faces this way."
    velocity: float | Vec3 = 0.5
    "Speed along the heading [m/s], or a velocity vector [m/s]."
    path: list[tuple[float, float, float, float] | tuple[float, float, float, float, float]] | None = None
    "Time table of positions [[t, x, y, z], ...] [s, m], or with headings [[t, x, y, z, heading_deg], ...] (the structure turns about its reference point: a ship turning); linear in between, held after the end; replaces velocity (and heading_deg: the first row's heading)."
    ramp_time: NonNegative = 0.0
    "The velocity ramps linearly from 0 over this time [s] (velocity motion only)."
    slope_deg: Annotated[float, Field(gt=0, le=90)] = 45.0
    "Plane or cone slope from horizontal [deg] (90 = vertical wall); the face's normal points forward (a cone's: outward) and up."
    width: Positive = 20.0
    "Plane width across the heading [m]."
    length_below: NonNegative = 4.0
    "Plane and cone: length along the slope below the water line [m]; cylinder: depth of its bottom below the water line [m]."
    length_above: Positive = 6.0
    "Plane and cone: length along the slope above the water line [m]; cylinder: height of its top above the water line [m]."
    youngs_modulus: Positive = 20.0e9
    "Structure Young's modulus E_s [Pa] (enters the effective contact modulus E*)."
    poisson_ratio: Annotated[float, Field(gt=-1.0, lt=0.5)] = 0.3
    "Structure Poisson ratio [-]."
    friction: NonNegative | None = None
    "Ice-structure friction for this structure [-] (default contact.ice_structure_friction)."
    moment_reference: Vec3 | None = None
    "Point about which moments are taken [m], moving with the structure (default: its initial reference point)."
    file: str | None = None
    "'mesh': the surface file (STL, OBJ, PLY, VTU, ... anything meshio reads), in its own frame: +x forward (turned to heading_deg), z up, z = 0 at center_z; a relative path is taken from the case file's folder. Closed, or open with its normals facing the ice."
    scale: Positive = 1.0
    "'mesh': factor on the file's coordinates to metres [-] (0.001 for a file in mm)."
    entrance_deg: Annotated[float, Field(gt=0, lt=90)] = 25.0
    "'wedge_bow': waterline entrance half-angle alpha, between the waterline and the centreline [deg]."
    parallel_length: Positive = 10.0
    "'wedge_bow': length of the parallel body aft of the bow's shoulder at the keel [m] (the model is cut square there)."
    dynamics: StructureDynamics | None = None
    "The structure moves under its ice load (a compliant structure, a ship under thrust): [structure.dynamics]; default: it follows its path rigidly."
    panels: list[Panel] = []
    "Parts of the surface whose loads and mean pressures are recorded on their own ([[structure.panels]]: lo, hi, name, area): panels.csv, summary.json -> structures.<name>.panels; at most 256 in a case."

    panel_grid: PanelGrid | None = None
    "A grid of panels ([structure.panel_grid]: lo, hi, counts, name): a pressure map of the surface; its cells count towards the 256."

    @property
    def all_panels(self) -> list[Panel]:
        "The panels, then the grid's cells."
        return list(self.panels) + (self.panel_grid.cells() if self.panel_grid is not None else [])

    @property
    def panel_count(self) -> int:
        "The panels and the grid's cells, counted without making the cells."
        return len(self.panels) + (math.prod(self.panel_grid.counts) if self.panel_grid is not None else 0)

    @model_validator(mode="after")
    def _panel_names(self) -> "Structure":
        cells = self.panel_count - len(self.panels)
        if self.panel_count > MAX_PANELS:
            what = (f"structure.panel_grid.counts = {list(self.panel_grid.counts)}: {cells} cells and "
                    if self.panel_grid is not None else "structure.panels: ")
            raise ValueError(f"{what}{len(self.panels)} panels; allowed: at most {MAX_PANELS} in a case")
        names = panel_names(self.all_panels)
        seen = {n for n in names if names.count(n) > 1}
        if seen:
            raise ValueError(f"structure.panels: name(s) {sorted(seen)} used twice; allowed: one name per panel")
        return self

    @model_validator(mode="after")
    def _path_sorted(self) -> "Structure":
        if self.path is not None:
            times = [p[0] for p in self.path]
            if len(times) < 1 or any(b <= a for a, b in zip(times, times[1:])):
                raise ValueError(f"structure.path: times {times} must be strictly increasing")
            widths = sorted({len(p) for p in self.path})
            if len(widths) > 1:
                raise ValueError(f"structure.path: rows of {widths} values; allowed: all [t, x, y, z] or all "
                                 "[t, x, y, z, heading_deg]")
            if widths == [5] and self.heading_deg not in (0.0, self.path[0][4]):
                raise ValueError(f"structure.heading_deg = {self.heading_deg}: the path gives the headings (its first "
                                 f"row {self.path[0][4]}); allowed: leave heading_deg out")
        return self

    @field_validator("file")
    @classmethod
    def _absolute(cls, value: str | None) -> str | None:
        # Absolute once parsed, so a stored case (case.json, a sweep's task) reads the same file from anywhere.
        return None if value is None else str(Path(value).expanduser().resolve())

    @model_validator(mode="after")
    def _surface_file(self, info: ValidationInfo) -> "Structure":
        if self.kind == "mesh":
            if self.file is None:
                raise ValueError("structure.file: missing; a 'mesh' structure needs the path of its surface file")
            # Read and checked here, so a bad file is bad input; a restart has the surface stored instead.
            if not (info.context or {}).get("surfaces_stored"):
                from .sim.surfaces import load_surface

                load_surface(self.file)
        elif self.file is not None:
            raise ValueError(f"structure.file = '{self.file}': only a 'mesh' structure reads a file (kind is "
                             f"'{self.kind}')")
        return self

    @model_validator(mode="after")
    def _cone_has_a_top(self) -> "Structure":
        if self.kind == "cone":
            inward = self.length_above * math.cos(math.radians(self.slope_deg))
            if inward >= self.radius:
                raise ValueError(f"structure.length_above = {self.length_above}: a cone of water-line radius "
                                 f"{self.radius} m at {self.slope_deg} deg reaches its axis {inward:.2f} m in; "
                                 f"allowed below {self.radius / max(math.cos(math.radians(self.slope_deg)), 1e-12):.2f} m")
        return self


class Region(_Section):
    """A set of particles selected by shape; `velocity` is prescribed on the `fix` components."""

    shape: Literal["box", "disk", "edge"] = "box"
    "'box' (min/max corners), 'disk' (center, radius) or 'edge' (side of the floe's bounding box within `depth`)."
    min: Vec2 = (-1e30, -1e30)
    "Box lower corner [m]."
    max: Vec2 = (1e30, 1e30)
    "Box upper corner [m]."
    center: Vec2 = (0.0, 0.0)
    "Disk centre [m]."
    radius: NonNegative = 0.0
    "Disk radius [m]."
    side: Literal["left", "right", "bottom", "top"] = "left"
    "Edge of the bounding box for shape='edge'."
    depth: NonNegative = 0.0
    "Distance from the edge within which particles are selected [m] (0: one spacing)."


class Hold(Region):
    velocity: Vec3 = (0.0, 0.0, 0.0)
    "Prescribed velocity [m/s] on the fixed components."
    fix: list[Literal["x", "y", "z"]] = ["x", "y", "z"]
    "Velocity components that are prescribed."
    ramp_time: NonNegative = 0.0
    "Velocity ramps linearly from 0 over this time [s]."


class Load(Region):
    shape: Literal["box", "disk", "edge"] = "disk"
    "'box' (min/max corners), 'disk' (center, radius) or 'edge' (side of the floe's bounding box within `depth`)."
    force: Vec3 = (0.0, 0.0, -1.0e4)
    "Total force at full load [N], spread over the region by particle area."
    ramp_time: NonNegative = 0.0
    "Load ramps linearly from 0 to `force` over this time [s] (0: applied at once)."
    rate: Vec3 | None = None
    "Alternative to force/ramp_time: load grows without bound at this rate [N/s]."


class Run(_Section):
    duration: Positive = 10.0
    "Simulated time [s]."
    dt: Positive | Literal["auto"] = "auto"
    "Time step [s] or 'auto' (dt_safety x the Gershgorin critical step)."
    dt_safety: Annotated[float, Field(gt=0, le=1)] = 0.25
    "Fraction of the critical time step used by dt='auto' [-]."
    output_interval: Positive = 0.5
    "Simulated time between output frames [s]."
    load_interval: Positive = 0.05
    "Simulated time between rows of loads.csv [s]; each row is the structure load averaged over the interval."
    extreme_load_exposures: Annotated[list[Positive], Field(max_length=8)] = [600.0, 3600.0]
    "Durations of the same interaction [s] for which summary.json gives the largest horizontal load to expect, from the statistics of the run's breaking peaks (structures.<name>.extremes; docs/structures.md 'Extreme loads'); [] for the fits alone."
    mass_scale: Annotated[float, Field(ge=1)] = 1.0
    "Inertia scaling for quasi-static relaxation only (1 = true dynamics) [-]."
    viscous_damping: NonNegative = 0.0
    "Mass-proportional velocity damping for quasi-static relaxation only (0 = none) [1/s]."
    device: str | None = None
    "'cpu', 'cuda' or 'cuda:N'; default CUDA when present, else CPU."
    graph: bool = True
    "Replay each 10-step block between contact-candidate checks as one captured graph (a CUDA graph on a GPU, Warp's CPU graph on the CPU): the same results bit for bit, without the per-launch Python overhead; false: launch kernel by kernel (docs/gpu.md)."
    gravity: NonNegative = 9.81
    "Gravity g [m/s^2]."
    # --- checkpoints and output format (issue 5) ---
    checkpoint_interval: Positive | None = None
    "Simulated time between HDF5 checkpoints [s] (None: none by simulated time)."
    checkpoint_wall_interval: Positive | None = 1800.0
    "Wall-clock time between HDF5 checkpoints [s] (None: none by wall time)."
    checkpoint_keep: Annotated[int, Field(ge=1)] = 3
    "Number of most recent checkpoints kept in OUT/checkpoints/ [-]."
    output_format: Literal["vtu", "vtkhdf"] = "vtu"
    "Particle frames as VTU (+ particles.pvd) or VTKHDF (+ particles.vtkhdf.series, for large runs)."


class Case(_Section):
    name: str = "case"
    "The case's name (the preset's or the file's stem by default), in outputs and reports."
    description: str = ""
    "One line on what the case is, in reports."
    ice: Ice = Ice()
    "The ice's thickness, densities, elasticity, strengths and how they vary ([ice])."
    water: Water = Water()
    "The water under the ice: buoyancy, drags, current, waves ([water])."
    wind: Wind | None = None
    "Wind driving the ice ([wind]); none by default."
    mesh: Mesh = Mesh()
    "The ice's outline (rectangle, polygon, floes or a floe field) and its triangulation ([mesh])."
    bond: Bond = Bond()
    "The bond model, its calibration and failure ([bond])."
    contact: Contact = Contact()
    "Ice-ice and ice-structure contact: friction, laws, crushing, candidate search ([contact])."
    structure: list[Structure] = []
    "Rigid structures ([structure] for one, [[structure]] for several)."
    hold: list[Hold] = []
    "Regions of particles held at a prescribed velocity ([[hold]])."
    load: list[Load] = []
    "Patch loads on the ice ([[load]])."
    run: Run = Run()
    "Duration, time step, outputs, checkpoints and device ([run])."

    @field_validator("structure", mode="before")
    @classmethod
    def _one_structure(cls, value):
        return [value] if isinstance(value, dict) else value

    @model_validator(mode="after")
    def _outline_given(self) -> "Case":
        m = self.mesh
        given = [k for k, v in (("polygon", m.polygon), ("floes", m.floes or None), ("floe_field", m.floe_field))
                 if v is not None]
        if len(given) > 1:
            raise ValueError(f"mesh: {' and '.join(given)} are both given; allowed: one of polygon, floes, floe_field")
        if m.holes and m.polygon is None:
            raise ValueError("mesh.holes: holes need a polygon around them (mesh.polygon)")
        if m.polygon is None and not m.floes and (m.width is None or m.height is None):
            raise ValueError("mesh: give width and height, a polygon or floes")
        if self.ice.initial_velocity == "free_drift" and not (self.water.enabled and self.water.skin_drag > 0):
            raise ValueError("ice.initial_velocity: 'free_drift' needs the water's skin drag, which balances the wind "
                             "(water.enabled = true and water.skin_drag > 0); allowed otherwise: an [x, y] velocity")
        if m.floe_thickness and len(m.floe_thickness) != len(m.floes):
            raise ValueError(f"mesh.floe_thickness: {len(m.floe_thickness)} values for {len(m.floes)} floes; "
                             "allowed: one thickness per floe of mesh.floes, in their order")
        panels = sum(s.panel_count for s in self.structure)
        if panels > MAX_PANELS:
            raise ValueError(f"structure.panels: {panels} panels in the case; allowed: at most {MAX_PANELS}")
        if self.ice.fracture_toughness is not None and self.bond.model != "calibrated":
            raise ValueError(f"ice.fracture_toughness: given with bond.model = '{self.bond.model}'; allowed: the "
                             "calibrated bond model only (the thesis' bonds break on one displacement)")
        if self.water.enabled:
            self._check_afloat()
        return self

    def _check_afloat(self) -> None:
        """ValueError unless the ice floats (ice denser than the water has no buoyancy to stand on) and the
        water is deeper than its draft. Snow heavy enough to flood the ice is refused at the particles'
        own thicknesses (sim.builder.hydrostatic_draft)."""
        ice, rho_w = self.ice, self.water.density
        if ice.density >= rho_w:
            raise ValueError(f"ice.density = {ice.density:g}: ice this dense sinks in water of water.density = "
                             f"{rho_w:g}; allowed: below water.density (or water.enabled = false, a dry sheet)")
        draft = ice.areal_mass() / rho_w
        if self.water.depth is not None and self.water.depth <= draft:
            raise ValueError(f"water.depth = {self.water.depth:g}: no deeper than the ice's draft {draft:.3g} m; "
                             "allowed: deeper than the draft (the sea floor is not modelled)")


# ----------------------------------------------------------------------------------------------
# Loading, overrides, errors


def preset_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("rmib.cases").iterdir() if p.name.endswith(".toml"))


def _read_toml(source: str | Path) -> tuple[dict, str]:
    """Return (data, name) for a preset name or a TOML path."""
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise CaseError(f"case file '{source}' not found")
        text, name = path.read_text(), path.stem
    else:
        names = preset_names()
        if str(source) not in names:
            raise CaseError(f"case '{source}' is neither a TOML file nor a preset; presets: {', '.join(names)}")
        text, name = (resources.files("rmib.cases") / f"{source}.toml").read_text(), str(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"case '{source}': invalid TOML: {exc}") from None
    folder = path.parent if path.suffix == ".toml" or path.exists() else Path(str(resources.files("rmib.cases")))
    return _files_from(data, folder), name


def _files_from(data: dict, folder: Path) -> dict:
    """The case with its structures' and thickness map's relative `file` paths taken from the case file's folder."""
    items = data.get("structure")
    thickness_map = data.get("ice", {}).get("thickness_map") if isinstance(data.get("ice"), dict) else None
    for item in ([items] if isinstance(items, dict) else items if isinstance(items, list) else []) + [thickness_map]:
        if isinstance(item, dict) and isinstance(item.get("file"), str) and not Path(item["file"]).expanduser().is_absolute():
            item["file"] = str(folder / item["file"])
    return data


def parse_override(text: str) -> tuple[str, Any]:
    """'ice.thickness=0.5' -> ('ice.thickness', 0.5). Values are TOML values; bare words are strings."""
    if "=" not in text:
        raise CaseError(f"--set '{text}': expected KEY=VALUE, e.g. ice.thickness=0.5")
    key, raw = (s.strip() for s in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


# Keys that give one quantity two ways: overriding one way drops the other from the data overridden (the
# later source wins), so `--set ice.brine.volume=0.05` works on a preset that sets ice.flexural_strength.
ALTERNATIVES = ((("ice.brine",), ("ice.flexural_strength",)),
                (("ice.brine.volume",), ("ice.brine.salinity", "ice.brine.temperature")))


def _drop_alternatives(data: dict, keys: list[str]) -> None:
    """Remove from data the keys that the overridden keys give another way (ALTERNATIVES)."""
    touches = lambda group: any(k == g or k.startswith(g + ".") for k in keys for g in group)  # noqa: E731
    for first, second in ALTERNATIVES:
        if touches(first) != touches(second):
            for dotted in second if touches(first) else first:
                *path, last = dotted.split(".")
                node = data
                for p in path:
                    node = node.get(p) if isinstance(node, dict) else None
                if isinstance(node, dict):
                    node.pop(last, None)


def apply_overrides(data: dict, overrides: list[str] | dict | None) -> dict:
    """Set dotted keys. A list section ([[structure]]) is reached as 'structure.1.x', or 'structure.x' when it
    has one item. A key given another way in data (ALTERNATIVES) replaces that way."""
    data = copy.deepcopy(data)
    items = overrides.items() if isinstance(overrides, dict) else [parse_override(o) for o in overrides or []]
    items = list(items)
    _drop_alternatives(data, [key for key, _ in items])
    for key, value in items:
        parts = key.split(".")
        node, k = data, 0
        while k < len(parts) - 1:
            p = parts[k]
            node = node.setdefault(p, {})
            if isinstance(node, list):
                if parts[k + 1].isdigit():
                    k += 1
                    index = int(parts[k])
                    if index >= len(node):
                        raise CaseError(f"--set {key}: '{p}' has {len(node)} item(s), no item {index}")
                elif len(node) == 1:
                    index = 0
                else:
                    raise CaseError(f"--set {key}: '{p}' has {len(node)} items; name one, e.g. {p}.0.{parts[-1]}")
                if k == len(parts) - 1:
                    raise CaseError(f"--set {key}: give a key inside the list item")
                node = node[index]
            if not isinstance(node, dict):
                raise CaseError(f"--set {key}: '{p}' is not a section")
            k += 1
        node[parts[-1]] = value
    return data


def _section_models(annotation) -> list[type[BaseModel]]:
    """The section models a field's annotation holds (through Optional, list, Annotated and unions)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _section_models(arg)]


def _unknown_key_message(loc: tuple) -> str:
    """'unknown key', with the nearest known key and the keys the section allows (an error names what is
    allowed). The section is found by walking the Case model along the error's location: a field name
    enters its section, a list index stays, and a tagged union's tag (`mesh.refine.0.disk`) picks its kind."""
    models: list[type[BaseModel]] = [Case]
    for part in loc[:-1]:
        inner = [m for model in models if part in model.model_fields
                 for m in _section_models(model.model_fields[part].annotation)]
        tagged = [m for m in models if "kind" in m.model_fields and m.model_fields["kind"].default == part]
        models = inner or tagged or models
    allowed = sorted({name for model in models for name in model.model_fields})
    if not allowed:
        return "unknown key"
    section = ".".join(str(p) for p in loc[:-1] if isinstance(p, str) and not p[:1].isdigit())
    close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
    hint = f"did you mean '{close[0]}'? " if close else ""
    where = f"[{section}]" if section else "the top level"
    return f"unknown key ({hint}{where} allows: {', '.join(allowed)})"


def _union_tag(part) -> bool:
    """Whether a loc element names a member of a union type ('tuple[float, float]', 'constrained-float',
    "literal['iso','off']", 'none'), which pydantic appends to the key of each member's error."""
    return isinstance(part, str) and (not part.isidentifier() or part in ("none", "float", "int", "str", "bool"))


def _format_error(exc: ValidationError) -> str:
    errors = exc.errors()
    err = errors[0]
    msg = err["msg"]
    path = err["loc"]
    if path and _union_tag(path[-1]):
        # A value that fits no member of a union: one error per member; name the key once, join what each allows.
        members = [e for e in errors if e["loc"][:-1] == path[:-1] and _union_tag(e["loc"][-1])]
        path, msg = path[:-1], "; or ".join(e["msg"] for e in members)
        errors = [e for e in errors if e not in members] + [err]
    loc = ".".join(str(p) for p in path)
    value = err.get("input")
    shown = json.dumps(value, default=str) if not isinstance(value, dict) else "{...}"
    if len(shown) > 60:
        shown = shown[:57] + "..."
    more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
    if err["type"] == "missing":  # the input is the section around the key, not a value of it
        return f"{loc}: missing; this key is required here{more}"
    if err["type"] == "extra_forbidden":
        msg = _unknown_key_message(err["loc"])
    if err["type"] == "value_error" and isinstance(value, dict):  # a section's check: its message names the key
        return f"{msg.removeprefix('Value error, ')}{more}"
    return f"{loc or 'case'} = {shown}: {msg}{more}"


def build_case(data: dict, name: str = "case", surfaces_stored: bool = False) -> Case:
    """The validated case. surfaces_stored: the structures' surface files are not read (a restart has them
    in its checkpoint)."""
    data = dict(data)
    data.setdefault("name", name)
    try:
        return Case.model_validate(data, context={"surfaces_stored": surfaces_stored})
    except ValidationError as exc:
        raise CaseError(_format_error(exc)) from None


def load_case(source: str | Path | None = None, overrides: list[str] | dict | None = None, quick: bool = False) -> Case:
    """Load a preset name or TOML path (None: the default case) and apply KEY=VALUE overrides.

    quick=True first applies the case's own `[quick]` table of dotted overrides (a short, coarse variant
    for demos and CI); a case without one gets an error."""
    data, name = _read_toml(source or "default")
    quick_table = data.pop("quick", None)
    if quick:
        if not quick_table:
            raise CaseError(f"case '{source or 'default'}' has no [quick] variant; run it without --quick")
        if not isinstance(quick_table, dict):
            raise CaseError(f"case '{source}': [quick] must be a table of dotted keys, e.g. \"mesh.spacing\" = 2.0")
        data = apply_overrides(data, quick_table)
        name = f"{name}-quick"
    return build_case(apply_overrides(data, overrides), name)


def case_to_dict(case: Case) -> dict:
    return case.model_dump(mode="json")
