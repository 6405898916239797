"""Which rung of the plant ladder a flight integrates: the ``plant`` setting and a vehicle's ``[aero]`` table.

The rungs, by the name the ``plant`` setting takes (``[study] plant``, ``[campaign] plant``, a
scenario's ``plant``, ``[tune] plant``; :data:`PLANT_NAMES`):

* ``"euler"`` (the default): the paper's 12-state model, eqs. (9)-(19), :mod:`quadctl.model`;
  singular at 90 deg of pitch (the flight fails there, cause ``euler_singularity``);
* ``"rigid_body"``: the same forces and moments on a 13-state rigid body with a unit quaternion
  (:mod:`quadctl.plants.rigid_body`), defined at every attitude;
* ``"aero"``: that rigid body driven by the four rotor speeds with RotorPy's rotor aerodynamics
  (:mod:`quadctl.plants.aero`): the vehicle's rotor layout ('+' or X, :func:`quadctl.plants.aero.from_model_params`)
  and its :class:`~quadctl.params.AeroCoefficients` (a vehicle's ``[aero]`` table; all zero by default,
  which is rung 2 on the rotors' speeds).

What the controllers, the outer loop, the metrics, the envelope and the log read is the same on
every rung: the 12-state Euler vector (6-state for the attitude subsystem), the **Euler view** of the
plant's own state (:mod:`quadctl.sim.plants`). A flight's :class:`PlantModel` is the rung and the
coefficients; the controllers' design model stays :class:`~quadctl.params.ModelParams`, which is what
lets a flight be designed on one rung and flown on another.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from quadctl.errors import ConfigError
from quadctl.params import NO_AERO, AeroCoefficients

#: The rungs by name -> their code in :class:`~quadctl.sim.flight_params.FlightParams` (``fp.rung``).
RUNGS: dict[str, int] = {"euler": 0, "rigid_body": 1, "aero": 2}
#: The names the ``plant`` setting takes, rung by rung.
PLANT_NAMES: tuple[str, ...] = tuple(RUNGS)
#: The codes of the rungs.
EULER, RIGID_BODY, AERO = RUNGS["euler"], RUNGS["rigid_body"], RUNGS["aero"]
#: What each rung is, for messages and ``--help``.
PLANT_DOC = ("plant model: 'euler' (the paper's 12-state Euler model, singular at 90 deg of pitch), "
             "'rigid_body' (the same forces on a quaternion rigid body), 'aero' (that body on its rotor "
             "speeds with RotorPy's rotor aerodynamics and the vehicle's [aero] coefficients)")


def check_plant(name: object, where: str = "plant") -> str:
    """``name`` if it names a rung (:data:`PLANT_NAMES`); one ConfigError naming ``where`` and the allowed
    values otherwise."""
    if not isinstance(name, str) or name not in RUNGS:
        raise ConfigError(f"{where}: plant {name!r} is unknown; allowed: {', '.join(PLANT_NAMES)}")
    return name


@dataclass(frozen=True)
class PlantModel:
    """The rung a flight integrates (``kind``, one of :data:`PLANT_NAMES`) and, for ``"aero"``, the vehicle's
    rotor aerodynamics (``aero``). Hashable and comparable: a campaign run carries it in its spec."""

    kind: str = "euler"
    aero: AeroCoefficients = field(default_factory=AeroCoefficients)

    def __post_init__(self) -> None:
        """One ConfigError for an unknown rung, naming the allowed ones."""
        check_plant(self.kind)
        if not isinstance(self.aero, AeroCoefficients):
            raise ConfigError(f"plant.aero must be AeroCoefficients, got {type(self.aero).__name__}")

    @property
    def rung(self) -> int:
        """The rung's code (:data:`RUNGS`)."""
        return RUNGS[self.kind]


#: The paper's plant (rung 1), every flight's default.
EULER_PLANT = PlantModel()


def plant_model(kind: str | PlantModel | None, aero: AeroCoefficients | None = None) -> PlantModel:
    """The :class:`PlantModel` of a rung's name (None: ``"euler"``) with ``aero`` (default: none), or ``kind``
    itself if it is one."""
    if isinstance(kind, PlantModel):
        return kind
    return PlantModel("euler" if kind is None else kind, NO_AERO if aero is None else aero)


__all__ = [
    "AERO",
    "EULER",
    "EULER_PLANT",
    "PLANT_DOC",
    "PLANT_NAMES",
    "RIGID_BODY",
    "RUNGS",
    "PlantModel",
    "check_plant",
    "plant_model",
]
