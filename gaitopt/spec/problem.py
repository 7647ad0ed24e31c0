"""The problem file's own sections: the CPG's constants, the gait, the simulation settings.

:class:`ProblemSpec` is the problem file as written (the robot still a path, ``optimize:``
validated by :mod:`.optimize`); :func:`gaitopt.spec.load.problem_from_dict` resolves the
robot and checks the sections against each other.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, model_validator

from .base import Angle, Dimensionless, FieldError, Frozen, si
from .optimize import OptimizeSpec


class CPGConstants(Frozen):
    """Drive-to-oscillator constants (MODEL.md section 4).

    The paper does not publish its constants. Defaults keep Ijspeert et al. (2007)'s body
    values except the frequency gain, chosen so that nu(5) = 1.65 Hz (the paper's Fig. 5).
    """

    drive_low: Dimensionless = 1.0
    drive_high: Dimensionless = 5.0
    frequency_gain: si("Hz", gt=0) = Field(0.27, description="c_nu1 [Hz per unit drive]; "
                                            "choice: 0.27*5 + 0.3 = 1.65 Hz (paper Fig. 5)")
    frequency_offset: si("Hz", ge=0) = Field(0.3, description="c_nu0, Ijspeert 2007")
    amplitude_gain: si("rad", ge=0) = Field(0.065, description="c_R1, Ijspeert 2007")
    amplitude_offset: si("rad", ge=0) = Field(0.196, description="c_R0, Ijspeert 2007")
    amplitude_scales: list[si("1", ge=0)] | None = Field(
        None, description="per-joint factor on R(d) (body joints, then fins); default 1; "
                          "not negative, as gait.amplitudes (R < 0 swings that joint as "
                          "|R| half a cycle later, outside the optimiser's amplitude bounds)")
    convergence_rate: si("1/s", gt=0) = Field(20.0, description="a, Ijspeert 2007")
    coupling_weight: si("1/s", ge=0) = Field(10.0, description="neighbour weights, Ijspeert")

    @model_validator(mode="after")
    def _drive_range(self) -> "CPGConstants":
        if self.drive_low >= self.drive_high:
            raise FieldError("drive_low", f"{self.drive_low} must be below drive_high "
                                           f"{self.drive_high}")
        return self

    def frequency(self, drive: float) -> float:
        """nu(d) [Hz]; 0 outside the saturation range."""
        if not self.drive_low <= drive <= self.drive_high:
            return 0.0
        return self.frequency_gain * drive + self.frequency_offset

    def amplitude(self, drive: float) -> float:
        """R(d) [rad]; 0 outside the saturation range (the robot rests)."""
        if not self.drive_low <= drive <= self.drive_high:
            return 0.0
        return self.amplitude_gain * drive + self.amplitude_offset


class Drive(Frozen):
    left: Dimensionless = Field(ge=0, description="d_l, feeds the L (dorsal) oscillators")
    right: Dimensionless = Field(ge=0, description="d_r, feeds the R (ventral) oscillators")


class Gait(Frozen):
    drive: Drive
    angle_of_attack: Angle = Field(0.0, description="alpha of the pectoral fins")
    phase_lags: list[Angle] | None = Field(
        None, description="lag between body joints k and k+1 (n_body - 1 values); "
                          "default 2*pi/n_body (Ijspeert's phase bias)")
    fin_phase: Angle = Field(0.0, description="psi_f: lag of the fins behind joint 1")
    amplitudes: list[si("rad", ge=0)] | None = Field(
        None, description="set R_j per joint directly (joint amplitude is 2 R_j); "
                          "default: from the drive")
    frequency: si("Hz", gt=0) | None = Field(None, description="set nu directly")
    initial_phase: Angle = Field(0.0, description="phase of the L oscillators at t = 0; "
                                                  "pi mirrors the gait (phi -> -phi)")


class InitialState(Frozen):
    position: tuple[float, float, float] = Field((0.0, 0.0, 0.0),
                                                 description="X [m], Z [m], Theta [rad]")
    velocity: tuple[float, float, float] = Field((0.0, 0.0, 0.0),
                                                 description="dX [m/s], dZ [m/s], dTheta [rad/s]")


class Simulation(Frozen):
    duration: si("s", gt=0) = 10.0
    integrator: Literal["cvodes", "rk4"] = "cvodes"
    rtol: Dimensionless = Field(1e-8, gt=0, lt=1)
    atol: Dimensionless = Field(1e-10, gt=0)
    rk4_step: si("s", gt=0) = Field(2.5e-3, description="RK4 step (documented accuracy)")
    samples_per_cycle: int = Field(64, ge=8, le=4096)
    average_cycles: int = Field(3, ge=1)
    initial: InitialState = InitialState()


NAME_MAX_LENGTH = 100


def plain_name(name: str) -> str:
    """``name`` if it is a plain name, fit to be the result folder ``results/<name>``.

    Plain: 1 to :data:`NAME_MAX_LENGTH` characters, no path separator, no control character
    (NUL included), not starting with a dot (so not ``.`` or ``..``, nor hidden), no
    surrounding spaces. ValueError otherwise.
    """
    shown = repr(name if len(name) <= 40 else name[:40] + "...")
    if not name or len(name) > NAME_MAX_LENGTH:
        problem = f"{len(name)} characters (1 to {NAME_MAX_LENGTH})"
    elif "/" in name or "\\" in name:
        problem = "a path separator"
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        problem = "a control character"
    elif name.startswith("."):
        problem = "a leading dot"
    elif name != name.strip():
        problem = "leading or trailing spaces"
    else:
        return name
    raise ValueError(f"expected a plain name (it names the result folder results/<name>), "
                     f"got {shown}: {problem}")


class ProblemSpec(Frozen):
    """The problem file as written (robot still a path)."""

    name: Annotated[str, AfterValidator(plain_name)] | None = None
    description: str = ""
    robot: str
    robot_overrides: dict[str, Any] = Field(default_factory=dict)
    mode: Literal["dolphin", "fish"] = Field(
        "dolphin", description="dolphin: the vertical plane (X, Z); fish: the horizontal plane, "
                               "posterior body swivelled by 90 deg (see model.parameters)")
    cpg: CPGConstants = CPGConstants()
    gait: Gait
    simulation: Simulation = Simulation()
    optimize: OptimizeSpec | None = Field(
        None, description="gait optimisation (gaitopt optimize); the gait is the initial "
                          "guess and the baseline of the comparison")

    @property
    def frequency(self) -> float:
        """nu [Hz] of the gait: set directly, or from the mean drive (0: the robot rests)."""
        if self.gait.frequency is not None:
            return self.gait.frequency
        return self.cpg.frequency(0.5 * (self.gait.drive.left + self.gait.drive.right))


