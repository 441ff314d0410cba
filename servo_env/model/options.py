"""The plant's model options: the choices the thesis leaves open, in one value.

:class:`ModelOptions` names every modelling choice of the plant core that is not
a physical parameter (``params.PlantParams``) nor a tuning, with the thesis's
equations as the default:

* ``cavitation`` -- ``False`` (default): no pressure floor, the thesis's equations
  5.34-5.37 as written.  ``True``: both chambers are floored at vacuum
  (``plant.P_CAV``), an option that lowers the new configuration's resonance from
  ``w*`` ~0.46 to ~0.33 at the thesis's input (README, "Where the model and the
  thesis differ").
* ``delta`` -- regularisation of ``sqrt`` near zero drop, ``orifice.DELTA`` (1 psi).
* ``phi_eps`` -- regularisation of the Coulomb load's sign, ``plant.PHI_EPS``.
* ``eps`` -- the velocity loop (eq. 5.6, ``equations.loop_current``): ``None``
  (default) is open loop, the thesis's runs; a number in
  ``[packing.EPS_MIN, packing.EPS_MAX]`` feeds the tachometer back with that ratio
  of the maximum error voltage to the maximum feedback voltage.  Open loop is
  left out of :meth:`ModelOptions.as_dict`, so every open-loop file reads as before.

Every analysis (``zone``, ``bode``, ``atlas``) takes ``model=ModelOptions(...)``;
an atlas stores the options it was computed with, and the env refuses to score one
model with an atlas of another.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from servo_env.common.checks import is_real
from servo_env.model.orifice import DELTA
from servo_env.model.packing import EPS_MAX, EPS_MIN, PHI_EPS
from servo_env.model.params import check_finite


@dataclass(frozen=True)
class ModelOptions:
    """Model options of the plant core (module docstring); validated on construction."""

    cavitation: bool = False
    delta: float = DELTA
    phi_eps: float = PHI_EPS
    eps: float | None = None

    def __post_init__(self):
        """Validate the options (``ValueError``) and store the numbers as floats."""
        if self.eps is not None:
            if not is_real(self.eps):
                raise ValueError(
                    f"eps must be None (open loop) or a number in [{EPS_MIN:g}, {EPS_MAX:g}]; "
                    f"got {self.eps!r}"
                )
            object.__setattr__(self, "eps", float(check_finite("eps", self.eps, EPS_MIN, EPS_MAX)))
        if not isinstance(self.cavitation, bool):
            raise ValueError(f"cavitation must be True or False; got {self.cavitation!r}")
        for name, hi in (("delta", 0.1), ("phi_eps", 0.1)):
            v = getattr(self, name)
            if not is_real(v):
                raise ValueError(f"{name} must be a number in (0, {hi}]; got {v!r}")
            object.__setattr__(self, name, float(check_finite(name, v, 0.0, hi, lo_open=True)))

    def pack_kwargs(self) -> dict:
        """The keyword arguments of ``plant.pack_params`` these options set."""
        return asdict(self)

    def as_dict(self) -> dict:
        """The options as a dict of their fields (:meth:`from_dict` reads it back).

        ``eps`` appears only in closed loop: an open-loop dict is the one of the releases
        before the loop existed, so atlases, tables and reports written then still match.
        """
        d = asdict(self)
        if d["eps"] is None:
            del d["eps"]
        return d

    @property
    def closed_loop(self) -> bool:
        """Whether the velocity loop is closed (``eps`` is a number)."""
        return self.eps is not None

    @classmethod
    def from_dict(cls, d: dict) -> ModelOptions:
        """Options from a dict such as an atlas's ``meta["model"]`` (unknown keys refused)."""
        if not isinstance(d, dict):
            raise ValueError(f"model options must be a dict; got {type(d).__name__}")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(
                f"unknown model options {sorted(unknown)}; known: "
                f"{sorted(cls.__dataclass_fields__)}"
            )
        return cls(**d)

    @classmethod
    def coerce(cls, model) -> ModelOptions:
        """``None`` (the defaults), a dict or a ``ModelOptions`` -> ``ModelOptions``."""
        if model is None:
            return cls()
        if isinstance(model, cls):
            return model
        return cls.from_dict(model)

    def label(self) -> str:
        """Short human-readable name: ``thesis`` or ``vacuum floor`` (plus changed knobs)."""
        parts = ["vacuum floor" if self.cavitation else "thesis"]
        default = ModelOptions(cavitation=self.cavitation)
        parts += [
            f"{k} {v:g}"
            for k, v in asdict(self).items()
            if k not in ("cavitation", "eps") and v != getattr(default, k)
        ]
        if self.eps is not None:
            parts.append(f"closed loop eps {self.eps:g}")
        return ", ".join(parts)
