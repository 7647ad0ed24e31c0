"""The robot file's schema: the links, the fins, the hydrodynamics, the buoyancy, the servos.

Every numeric value may be written plainly or as ``{value, unit, source, note}``
(:mod:`.base`); :func:`gaitopt.spec.load.provenance` collects the sources.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from .base import (Area, Dimensionless, FieldError, Frozen, Inertia, Length, Mass, Offset, si)


class LinkHydrodynamics(Frozen):
    """Per-link coefficients of the generalised hydrodynamics (MODEL.md section 8).

    Kelasidi et al.'s model class (Robotics and Biomimetics 2:8, 2015, eqs. (6)-(10)): drag
    linear and quadratic in the link's velocity relative to the water, along (u) and across
    (w) the link, applied at its area centroid, and a fluid moment on the rotating link.
    Every field is optional; omitted ones are 0. A robot that gives any of them (or a
    non-default ``hydrodynamics.added_mass_form`` or ``tail_reaction``) is built with the
    generalised model; the paper's terms (``hydrodynamics.normal_coefficient`` etc.) act on top.
    For the fin pair the values are one fin's, like its area.
    """

    linear_drag_axial: si("N*s/m", ge=0) | None = Field(
        None, description="c_t^I: linear drag along the link, F = -c u e(theta)")
    linear_drag_normal: si("N*s/m", ge=0) | None = Field(
        None, description="c_n^I: linear drag across the link, F = -c w n(theta)")
    quadratic_drag_axial: si("kg/m", ge=0) | None = Field(
        None, description="c_t^II: quadratic drag along the link, F = -c u|u| e(theta) "
                          "(on top of the head's approach stream)")
    quadratic_drag_normal: si("kg/m", ge=0) | None = Field(
        None, description="c_n^II: quadratic drag across the link, F = -c w|w| n(theta) "
                          "(on top of the normal pressure 1/2 rho C1 S)")
    added_inertia: si("kg*m^2", ge=0) | None = Field(
        None, description="lambda_1: rotational added inertia of the link, 1/2 lambda_1 "
                          "dtheta^2 in the kinetic energy")
    moment_linear: si("N*m*s", ge=0) | None = Field(
        None, description="lambda_2: fluid moment -lambda_2 dtheta on the rotating link")
    moment_quadratic: si("N*m*s^2", ge=0) | None = Field(
        None, description="lambda_3: fluid moment -lambda_3 dtheta|dtheta|")

    def uses_generalised_hydrodynamics(self) -> bool:
        return any(getattr(self, name) is not None for name in LinkHydrodynamics.model_fields)


#: The fins' coefficients (:class:`LinkHydrodynamics`) that fish mode sets to 0: edge-on and
#: held, nothing of them is normal to the plane of motion; their drag along the chord remains
#: (:mod:`gaitopt.model.parameters`; a sweep of one of them in fish mode alone is refused).
FISH_MODE_EDGE_ON = ("linear_drag_normal", "quadratic_drag_normal", "added_inertia",
                     "moment_linear", "moment_quadratic")


class Head(LinkHydrodynamics):
    """Link 0: the head with the swivel unit, hinged to link 1 at J1 = (X, Z)."""

    length: Length
    mass: Mass
    inertia: Inertia = Field(description="about the head's own centre of mass")
    com_offset: Offset = Field(description="J1 to the centre of mass, forward along the head")
    centroid_offset: Offset = Field(description="J1 to the area centroid, forward")
    normal_area: Area = Field(description="area facing motion normal to the head, dolphin mode")
    lateral_area: Area | None = Field(None, description="area facing lateral motion (fish mode)")
    cross_section: Area = Field(description="frontal cross-section S_delta (approach stream)")
    span: Length | None = Field(None, description="width used for strip-theory added mass")

    @model_validator(mode="after")
    def _offsets_on_link(self) -> "Head":
        _check_on_link(self, "head")
        return self


class BodyLink(LinkHydrodynamics):
    """A posterior body link k, hinged at its front joint J_k."""

    length: Length
    mass: Mass
    inertia: Inertia
    com_offset: Offset = Field(description="front joint to centre of mass, backward")
    centroid_offset: Offset = Field(description="front joint to area centroid, backward")
    normal_area: Area = Field(description="area facing motion normal to the link")
    span: Length | None = None

    @model_validator(mode="after")
    def _offsets_on_link(self) -> "BodyLink":
        _check_on_link(self, "body link")
        return self


class Fins(LinkHydrodynamics):
    """The pectoral fins: identical, hinged on the head, driven by one joint signal."""

    count: Literal[1, 2] = 2
    hinge_offset: Offset = Field(description="J1 to the fins' hinge, forward along the head")
    length: Length
    mass: Mass = Field(description="one fin")
    inertia: Inertia = Field(description="one fin, about its centre of mass")
    com_offset: Offset
    centroid_offset: Offset
    area: Area = Field(description="one fin's planform area")
    span: Length | None = None

    @model_validator(mode="after")
    def _offsets_on_link(self) -> "Fins":
        _check_on_link(self, "fin")
        return self


def _check_on_link(link: Any, what: str) -> None:
    for name in ("com_offset", "centroid_offset"):
        if getattr(link, name) > link.length:
            raise FieldError(name, f"{getattr(link, name)} m lies beyond the {what}'s "
                                    f"length {link.length} m")


class Hydrodynamics(Frozen):
    normal_coefficient: Dimensionless = Field(1.28, ge=0, description="C1, flat plate")
    axial_coefficient: Dimensionless = Field(0.295, ge=0, description="C2, bullet, head only")
    friction_ratio: Dimensionless = Field(0.5, ge=0, le=1,
                                          description="k_f: friction drag / approach stream")
    smoothing_speed: si("m/s", gt=0) = Field(1e-3, description="epsilon of |v|~sqrt(v^2+eps^2)")
    added_mass: bool = Field(False, description="strip-theory added mass (needs every span)")
    fin_moment_in_pitch: bool = Field(
        True, description="include the fins' moment in M_Theta; false reproduces eq. (5)")
    current: si("m/s") = Field(0.0, description="uniform water current along +X")
    added_mass_form: Literal["lagrangian", "morison"] = Field(
        "lagrangian", description="lagrangian: strip-theory added mass as kinetic energy "
        "(MODEL.md section 2); morison: the link force -m_a n (n . a) of Kelasidi et al. "
        "(2015) eq. (6), not derivable from an energy (needs added_mass)")
    tail_reaction: bool = Field(
        False, description="Lighthill's (1971) elongated-body reaction at the trailing edge "
        "of the last body link, F = 1/2 m w^2 e - m u w n with m the added mass per unit "
        "length there (needs added_mass; MODEL.md section 8)")

    def uses_generalised_hydrodynamics(self) -> bool:
        return self.added_mass_form != "lagrangian" or self.tail_reaction


class Buoyancy(Frozen):
    ratio: Dimensionless = Field(1.0, gt=0, description="buoyancy / weight, 1 = neutral")
    head_offset: si("m") = Field(0.0, description="centre of buoyancy above the head's centre "
                                                   "of mass (restoring pitch when > 0)")


class Servos(Frozen):
    stall_torque: si("N*m", gt=0)
    no_load_speed: si("rad/s", gt=0)


class Robot(Frozen):
    name: str
    description: str = ""
    water_density: si("kg/m^3", gt=0) = 1000.0
    gravity: si("m/s^2", ge=0) = 9.81
    head: Head
    body: list[BodyLink] = Field(min_length=1)
    fins: Fins | None = None
    hydrodynamics: Hydrodynamics = Hydrodynamics()
    buoyancy: Buoyancy = Buoyancy()
    servos: Servos

    @model_validator(mode="after")
    def _added_mass_needs_spans(self) -> "Robot":
        hyd = self.hydrodynamics
        for name, on in (("added_mass_form", hyd.added_mass_form != "lagrangian"),
                         ("tail_reaction", hyd.tail_reaction)):
            if on and not hyd.added_mass:
                raise FieldError(f"hydrodynamics.{name}", "acts through the added mass: it "
                                                           "needs hydrodynamics.added_mass: true")
        if self.hydrodynamics.added_mass:
            links = [self.head, *self.body] + ([self.fins] if self.fins else [])
            if any(link.span is None for link in links):
                raise FieldError("hydrodynamics.added_mass", "needs a 'span' on every link")
        if self.fins is not None and self.fins.hinge_offset > self.head.length:
            raise FieldError("fins.hinge_offset", f"{self.fins.hinge_offset} m lies beyond "
                                                   f"the head's length {self.head.length} m")
        return self

    @property
    def n_body(self) -> int:
        return len(self.body)

    @property
    def generalised_hydrodynamics(self) -> bool:
        """Whether the robot needs the generalised link hydrodynamics (MODEL.md section 8)."""
        links = [self.head, *self.body] + ([self.fins] if self.fins else [])
        return (self.hydrodynamics.uses_generalised_hydrodynamics()
                or any(link.uses_generalised_hydrodynamics() for link in links))

    @property
    def n_joints(self) -> int:
        return self.n_body + (1 if self.fins is not None else 0)

    def joint_names(self) -> list[str]:
        names = [f"J{k + 1}" for k in range(self.n_body)]
        return names + (["fins"] if self.fins is not None else [])


