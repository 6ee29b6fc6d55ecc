"""[time] and [damping]: the integrator (with its damping operator and stable step) and the run settings."""
from __future__ import annotations

from ..simulation import RunSettings


def make_integrator(cfg, model):
    """The scene's integrator. The reference tangent is assembled once: the elements' part
    calibrates the explicit stable step, the whole (with the springs' part) is the beta term's K0."""
    from ..integrators import CentralDifference, Damping, implicit
    from ..stable_step import StableStep, frequency_factor

    name = cfg["time"]["integrator"]
    if name == "static" and (model.controller is not None or model.component("contact") is not None):
        # muscles or contact: the steady-state equilibrium solver (tongue_fem.equilibrium)
        from ..equilibrium.static_scene import SteadyState

        return SteadyState(model, cfg["time"])
    d = model.damping  # the [damping] section, read once by the model's builder
    explicit = name == "central_difference"
    K_el = K0 = None
    if d.beta > 0 or explicit:
        st0, ctrl = model.initial_state(), model.passive_control()
        K_el = model.element_tangent(st0.x, ctrl)
        if d.beta > 0:  # the same reference tangent, with the springs' part
            K0 = (K_el + model.component_tangent(st0, ctrl)).tocsr()
    damping = Damping(model.mass, d.alpha, d.beta, K0)
    if explicit:
        bound = None
        if cfg["time"]["stable_step"] == "gershgorin":
            from ..gershgorin import GershgorinBound

            bound = GershgorinBound(model)
        elif cfg["time"]["stable_step"] == "gershgorin_current":
            from ..gershgorin import CurrentGershgorinBound

            bound = CurrentGershgorinBound(model)
        stable = StableStep(model, frequency_factor(model, K_el), d.treatment, d.alpha, d.beta, gershgorin=bound)
        return CentralDifference(model, d.treatment, damping=damping, stable_step=stable)
    return implicit.make(name, model, cfg["time"], damping=damping)


def run_settings(cfg) -> RunSettings:
    """The [scene] duration and the [time] / [output] keys of the time loop."""
    t = cfg["time"]
    return RunSettings(duration=cfg["scene"]["duration"], dt=None if t["dt"] == "auto" else float(t["dt"]),
                       safety=t["safety"], allow_unstable=t["allow_unstable"], output_every=cfg["output"]["every"],
                       check_every=t["check_every"], reestimate_every=t["reestimate_every"])
