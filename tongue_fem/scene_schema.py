"""The scene-file schema: every section and key a scene may hold, with type, default, unit and doc.

This table is the single source of truth for validation (``tongue_fem.scene``) and for the key
reference in the README (``scripts/scene_reference.py`` prints it as Markdown).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    name: str
    kind: str               # "float", "int", "bool", "str", "vec3", "floats", "strs", "table", "dt", "head", "number_or_list"
    default: object = None
    unit: str = ""
    doc: str = ""
    choices: tuple = ()
    min: float | None = None      # inclusive lower bound
    gt: float | None = None       # exclusive lower bound
    max: float | None = None      # inclusive upper bound
    required: bool = False


SECTIONS: dict = {
    "scene": [
        Key("name", "str", "scene", doc="name of the run (default output folder results/<name>)"),
        Key("duration", "float", 1.0, "s", "simulated time", gt=0.0),
        Key("description", "str", "", doc="free text, copied to summary.json"),
    ],
    "mesh": [
        Key("source", "str", "builtin:box",
            doc="builtin:tongue | builtin:box | icp (after `tongue-sim fetch icp`) | icp:<dir> | <meshio file>"),
        Key("resolution", "str", "medium", doc="builtin:tongue resolution", choices=("coarse", "medium", "fine")),
        Key("size", "vec3", [0.04, 0.02, 0.02], "m", "builtin:box edge lengths", gt=0.0),
        Key("divisions", "ints3", [8, 4, 4], "", "builtin:box cells along x, y, z", min=1),
        Key("origin", "vec3", [0.0, 0.0, 0.0], "m", "builtin:box lower corner"),
        Key("distortion", "float", 0.0, "", "builtin:box random interior-node shift, fraction of a cell", min=0.0, max=0.45),
        Key("element", "str", "hex8", doc="builtin:box and builtin:tongue cell type", choices=("hex8", "tet4")),
        Key("formulation", "str", "fbar", doc="hex8 formulation", choices=("full", "fbar", "reduced")),
        Key("tet_formulation", "str", "standard", doc="tet4 formulation", choices=("standard", "anp")),
        Key("hourglass", "float", 0.1, "", "reduced hex8: hourglass stiffness coefficient", min=0.0),
        Key("scale", "float", 1.0, "", "factor applied to the coordinates of a meshio file (e.g. 1e-3 for mm)", gt=0.0),
        Key("reference", "str", None, doc="stress-free positions of an imaged (gravity-loaded) mesh: a reference.npz "
            "written by `tongue-sim unload` (path relative to the scene file). The elements, fibers and springs "
            "take it as their rest configuration; the run starts at the mesh's imaged positions, at rest"),
    ],
    "material": [
        Key("model", "str", "yeoh", doc="passive law", choices=("yeoh", "neo_hookean", "mooney_rivlin")),
        Key("c10", "float", 1037.0, "Pa", "Yeoh/Mooney-Rivlin C10 (neo-Hookean: shear modulus / 2)", gt=0.0),
        Key("c20", "float", 486.0, "Pa", "Yeoh C20 (ignored for neo-Hookean and Mooney-Rivlin)", min=0.0),
        Key("c30", "float", 0.0, "Pa", "Yeoh C30", min=0.0),
        Key("c01", "float", 0.0, "Pa", "Mooney-Rivlin C01", min=0.0),
        Key("bulk_modulus", "float", None, "Pa", "K of U = K/2 (J-1)^2; default 10 x C10 (ArtiSynth's port)", gt=0.0),
        Key("density", "float", 1000.0, "kg/m^3", "tissue density", gt=0.0),
        Key("max_young_modulus", "float", 110.0e3, "Pa", "small-strain Young modulus at full activation (stiffening cap)", gt=0.0),
    ],
    "fixed": "list",        # [[fixed]] nodes = selector
    "prescribed": "list",   # [[prescribed]] nodes, displacement, ramp_time
    "load": "list",         # [[load]] nodes, total_force
    "gravity": [
        Key("acceleration", "float", 9.81, "m/s^2", "magnitude", min=0.0),
        Key("head", "head", "upright", "", "upright | supine | prone | head_down | pitch angle in degrees (90 = supine)"),
        Key("direction", "vec3", None, "", "explicit direction of gravity (normalised); overrides head"),
    ],
    "damping": [
        Key("alpha", "float", 0.0, "1/s", "mass-proportional Rayleigh constant", min=0.0),
        Key("beta", "float", 0.0, "s", "stiffness-proportional Rayleigh constant (K0 = reference tangent)", min=0.0),
        Key("beta_treatment", "str", "implicit", doc="implicit: averaged velocities, undamped step limit; explicit: damped limit",
            choices=("implicit", "explicit")),
    ],
    "time": [
        Key("integrator", "str", "central_difference", doc="time integrator",
            choices=("central_difference", "backward_euler", "newmark", "static")),
        Key("dt", "dt", "auto", "s", "\"auto\" (safety x stable limit, re-estimated) or a step in s"),
        Key("safety", "float", 0.9, "", "fraction of the stable step used by dt = \"auto\"", gt=0.0, max=1.0),
        Key("allow_unstable", "bool", False, doc="accept a dt above the stability limit"),
        Key("stable_step", "str", "element", doc="central difference: the elements' part of the stable-step bound: "
            "element (each cell's calibrated 2 c_d / L, DESIGN.md) | gershgorin (the lumped-mass system's "
            "Gershgorin row sums, strict at the reference geometry: 1.96x below the element bound on the ICP "
            "tongue, so fewer steps; other numbers than element's; not with the tet4 anp formulation) | "
            "gershgorin_current (the Gershgorin row sums of the elements' assembled tangent at the current state, "
            "taken at every re-estimate: strict where the tongue is, large-strain stiffening included; any formulation)",
            choices=("element", "gershgorin", "gershgorin_current")),
        Key("quality", "str", None, doc="preset: preview | paper | converged (see README)", choices=("preview", "paper", "converged")),
        Key("check_every", "int", 10, "", "steps between J <= 0 / energy-growth checks (non-finite values: every step)", min=1),
        Key("reestimate_every", "int", 50, "", "steps between stable-step re-estimates (0: never)", min=0),
        Key("mass_scaling_dt", "float", None, "s", "selective mass scaling: raise each element's step to this target", gt=0.0),
        Key("tolerance", "float", 1e-6, "", "implicit: Newton tolerance on the relative residual", gt=0.0),
        Key("increment_tolerance", "float", 1e-8, "m", "implicit: a stalled Newton solve (residual ratio > 0.5) is also converged when the largest nodal increment is below this and |r|/|f| < 100 x tolerance", gt=0.0),
        Key("max_iterations", "int", 25, "", "implicit: Newton iterations per step", min=1),
        Key("max_step_cuts", "int", 4, "", "implicit dynamics: a step whose Newton solve fails is taken again as two "
            "half steps, down to dt / 2^max_step_cuts (0: fail at once); converging steps are never cut", min=0),
        Key("load_steps", "int", 10, "", "static: load increments", min=1),
        Key("newton", "str", None, doc="implicit: modified (reuse the factorisation while it contracts; dynamics default) | full (static default)",
            choices=("modified", "full")),
        Key("contraction", "float", 0.5, "", "implicit, modified Newton: refactorise when the residual ratio exceeds this", gt=0.0, max=1.0),
        Key("default_dt", "float", 0.01, "s", "implicit: the step dt = \"auto\" gives", gt=0.0),
        Key("hht_alpha", "float", 0.0, "", "newmark: HHT-alpha numerical damping (0: average acceleration)", min=-1.0 / 3.0, max=0.0),
    ],
    "contact": [
        Key("pairs", "strs", [], "", "contact pairs: anatomy surfaces (hard_palate, soft_palate, mandible) or [contact.surfaces] names"),
        Key("fkn", "number_or_list", 0.1, "", "normal stiffness factor (Ansys FKN), one or one per pair", gt=0.0),
        Key("ftoln", "number_or_list", 2.0e-4, "m", "allowed penetration (Ansys FTOLN), one or one per pair", gt=0.0),
        Key("friction", "float", 0.0, "", "Coulomb friction coefficient", min=0.0),
        Key("al_update", "str", "quasi_static", doc="augmented-Lagrangian multiplier updates: quasi_static (a node is "
            "updated once its normal motion has been calm for a contact period; safe in impacts and initial "
            "penetrations) | pressing (every step while a node penetrates more than FTOLN and is not already moving "
            "out: fast and free of wind-up on the heavily damped, creeping tongue; the paper scenes use it) | always "
            "(every step while penetrating: winds up on slow tissue) | off (pure penalty)",
            choices=("quasi_static", "pressing", "always", "off")),
        Key("gate", "float", 0.5, "", "quasi_static updates: calm means normal motion amplitude < gate x FTOLN", gt=0.0),
        Key("al_relaxation", "float", 1.0, "", "multiplier update lambda <- lambda + r (p - lambda): r = 1 the textbook "
            "lambda <- p; below 1 each update is a fraction of it (a smaller integral gain on a contact mode)",
            gt=0.0, max=1.0),
        Key("al_release", "bool", False, doc="release a node outside its target by more than FTOLN that a held "
            "multiplier still pushes (lambda = 0; p = lambda - k g stays > 0 until g = lambda / k). Opt-in: false keeps "
            "rounds 1-16's numbers; the ICP strong-commands case needs it (a soft-palate chatter otherwise)"),
        Key("initial_penetration", "str", "keep", doc="contact nodes inside their target at the reference "
            "positions: keep (they start penetrating: a contact load at t = 0) | adjust (ANSYS' \"adjust to touch\": "
            "moved onto the target's closest point before the model is built, fiber and spring rest lengths "
            "recomputed; the moves are reported in summary.json and `info` as initial_penetration)",
            choices=("keep", "adjust")),
        Key("nodes", "str", None, "", "contact nodes for [contact.surfaces] pairs (selector; default: boundary nodes)"),
        Key("surfaces", "table", {}, "", "extra rigid targets: [contact.surfaces.NAME] type = plane | sphere | mesh"),
    ],
    "hyoid": [
        Key("spring_stiffness", "float", 25.0, "N/m", "stiffness of each hyoid spring", min=0.0),
        Key("mass", "float", 0.005, "kg", "hyoid bone mass (sets its density)", gt=0.0),
        Key("springs", "str", "icp", doc="the hyoid's springs: icp (every spring of the anatomy: the ICP files' 12, "
            "with the 2 thyrohyoid-membrane springs) | paper (the paper's 10: anterior and posterior digastric, "
            "sternohyoid, omohyoid, thyrohyoid per side, without the membrane); the built-in tongue has no "
            "membrane springs, so both give its 10", choices=("icp", "paper")),
    ],
    "muscles": [
        Key("model", "str", "lambda", doc="lambda (equilibrium point) | activation (direct excitation)", choices=("lambda", "activation")),
        Key("c", "float", 40.0, "1/m", "lambda model gain of M = rho (exp(c A) - 1)", gt=0.0),
        Key("mu", "float", 0.01, "s", "lambda model velocity gain", min=0.0),
        Key("delay", "float", 0.015, "s", "feedback delay", min=0.0),
        Key("force_velocity", "bool", True, doc="Laboissiere et al. 1996 force-velocity factor"),
        Key("stiffening", "bool", True, doc="activation stiffening of the cells of active muscles"),
        Key("lambda", "table", {}, "", "central command per muscle, fraction of its longest fiber's rest length "
            "(reached after shift_duration)"),
        Key("shift_duration", "float", 0.1, "s", "every [muscles.lambda] command shifts at a constant rate from the "
            "rest length (fraction 1) at t = 0 to its target at t = shift_duration, then holds it (GEPPETO's constant-"
            "rate shift between targets; 0.1 s: the literature default, REPRODUCTION.md); 0: a step at t = 0. "
            "[muscles.schedule] entries keep their own time course", min=0.0),
        Key("schedule", "table", {}, "", "per muscle: list of [time_s, fraction] targets, linear between them"),
        Key("rho", "table", {}, "N", "override of the force capability rho per muscle (Table 1)"),
        Key("excitation", "table", {}, "", "activation model: excitation in [0, 1] per muscle"),
        Key("max_force", "table", {}, "N", "activation model: maximal force per muscle (default rho)"),
    ],
    "acoustics": [  # tongue_fem.acoustics, computed after the run from the stored frames
        Key("lips_length", "float", 0.010, "m", "length of the parametric lip tube (after the incisors)", gt=0.0),
        Key("lips_area", "float", 3.0e-4, "m^2", "area of the lip tube (neutral opening)", gt=0.0),
        Key("larynx_length", "float", 0.020, "m", "length of the parametric larynx tube (glottis to the bottom of the pharynx wall)", gt=0.0),
        Key("larynx_area", "float", 0.4e-4, "m^2", "area of the larynx tube", gt=0.0),
        Key("grid_spacing", "float", 0.005, "m", "spacing of the semi-polar grid lines across the tract", gt=0.0, max=0.02),
        Key("min_area", "float", 1.0e-6, "m^2", "area of a closed section (tongue on the palate); the frame is flagged closed", gt=0.0),
        Key("frequency_min", "float", 100.0, "Hz", "lowest frequency searched for formants", gt=0.0),
        Key("frequency_max", "float", 5000.0, "Hz", "highest frequency searched for formants (F4 needs ~4-5 kHz)", gt=0.0),
        Key("frequency_step", "float", 10.0, "Hz", "step of the formant search grid (peaks are then refined)", gt=0.0, max=100.0),
        Key("alpha_beta", "str", "soquet2002_set1", doc="alpha-beta coefficient table, A = alpha d^beta per region (docs/ACOUSTICS.md)",
            choices=("soquet2002_set1", "soquet2002_set2")),
        Key("tube_model", "str", "sondhi_schroeter_1987", doc="losses, walls and radiation of the transmission line (docs/ACOUSTICS.md)",
            choices=("sondhi_schroeter_1987", "badin_fant_1984")),
    ],
    "output": [
        Key("directory", "str", None, doc="output folder (default results/<scene name>)"),
        Key("every", "float", 0.01, "s", "time between frames", gt=0.0),
        Key("vtu", "bool", False, doc="write frames/*.vtu for ParaView"),
        Key("contour", "bool", True, doc="write contour.png at the end"),
        Key("checkpoint_every", "float", None, "s", "simulated time between checkpoints (checkpoint.pkl, for "
            "`tongue-sim run SCENE --resume DIR`); default: only when SIGTERM, SIGHUP or Ctrl-C stops the run", gt=0.0),
    ],
}

LIST_SECTIONS = {
    "fixed": [Key("nodes", "selector", None, "", "node-set name, selector (\"x <= 0.0\", \"z > 0.01 and y < 0\") or list of them", required=True),
              Key("components", "strs", ["x", "y", "z"], "", "fixed displacement components (e.g. [\"y\"] for a symmetry plane y = const)")],
    "prescribed": [
        Key("nodes", "selector", None, "", "nodes to drive", required=True),
        Key("displacement", "vec3", None, "m", "final displacement", required=True),
        Key("ramp_time", "float", 0.0, "s", "linear ramp duration (0: applied at once)", min=0.0),
    ],
    "load": [
        Key("nodes", "selector", None, "", "nodes sharing the load", required=True),
        Key("total_force", "vec3", None, "N", "constant force split over the nodes by lumped mass", required=True),
    ],
}

SURFACE_KEYS = {
    "plane": {"type", "point", "normal"},
    "sphere": {"type", "center", "radius"},
    "mesh": {"type", "file", "scale", "flip"},
}
