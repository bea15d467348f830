"""A controller of one's own: PD feedback around the model's inverse-dynamics feedforward.

Run it through any command with ``--controller examples/my_controller.py:make``. The law is
one function on floats or numpy arrays, so it also runs in batches, sweeps and the
stability map. Units: gains in Pa/m and Pa*s/m, pressures in Pa, positions in m.
"""

from typing import NamedTuple

from controllers import Controller
from pm_mujoco.core.force_law import inverse_model_pressure
from pm_mujoco.core.params import MuscleParams


class PDParams(NamedTuple):
    kp_pa_per_m: float
    kd_pa_s_per_m: float
    model: MuscleParams


def pd_law(g, state, x, xd, xr, xrd, xrdd, p_applied):
    """Feedforward of the model along the reference, minus PD feedback on the tracking error."""
    feedforward = inverse_model_pressure(g.model, xr, xrd, xrdd)
    return feedforward - g.kp_pa_per_m * (x - xr) - g.kd_pa_s_per_m * (xd - xrd), state, ()


class ModelPD(Controller):
    law = staticmethod(pd_law)

    def __init__(self, kp_pa_per_m=5.0e6, kd_pa_s_per_m=5.0e4, *, model=None, **kwargs):
        super().__init__(name="model PD", **kwargs)
        self._params = PDParams(kp_pa_per_m, kd_pa_s_per_m, model if model is not None else MuscleParams())
        self.reset()


def make(kp_pa_per_m=5.0e6, kd_pa_s_per_m=5.0e4, dt_s=0.01, model=None, pressure_limits_pa=(0.0, 6.0e5)):
    """The factory the commands call: the gains, the control period [s], the model, the supply [Pa]."""
    return ModelPD(kp_pa_per_m, kd_pa_s_per_m, model=model, dt_s=dt_s, pressure_limits_pa=pressure_limits_pa)


#: The gains that ``pm-mujoco tune`` may search, with their (low, high) bounds.
make.TUNABLE_GAINS = {"kp_pa_per_m": (1.0e6, 2.0e7), "kd_pa_s_per_m": (1.0e4, 2.0e5)}
