"""Reader of the ICP (Buchaillard/Gerard) ANSYS tongue model as distributed with ArtiSynth.

The files are read from a directory the user gives (they are not part of this package; see their
ArtiSynth Models license). The directory may be the ``artisynth_tongue`` root (holding
``tongue3d/geometry``) or the ``geometry`` folder itself.

Node numbering of the resulting mesh
------------------------------------
* 0 .. 945: the tongue nodes (ANSYS ids 1..946, ``tongue.node``), so ArtiSynth's 0-based lists
  (``jawAttachments.txt``, ``hyoidAttachments.txt``) index them directly;
* 946, 947: the styloid points, ANSYS 4042 (y > 0) and 4037 (y < 0), as ArtiSynth numbers them;
  they belong to no cell and are fixed (node set ``styloid``);
* 948 ..: the 441 hyoid nodes (``hyoid.node`` order).

Cells: the 740 tongue hex8 (``tongue.elem`` order, VTK order, positive) then the 1344 hyoid tet4.

Target surfaces (documented choice)
-----------------------------------
* ``hard_palate``: the MAT 921 shells of ``tongueIcp.3.elem`` (442);
* ``soft_palate``: the MAT 932 shells (746, soft palate and pharyngeal wall);
* ``mandible``: the MAT 923 shells of ``mandible.elem`` (418), ANSYS' mandible *contact zone*, which
  is what the paper calls "the lower teeth and the inner face of the mandible"; the other 972 MAT 933
  shells are the rest of the jaw that the tongue cannot reach, so they would only cost search time.

Shells are split into triangles, oriented consistently patch by patch, and each patch is flipped
so that its normals point toward the tongue (an inverse-square-distance vote of the nearest tongue
node over the patch's triangles).

Springs: the 12 MAT 941 elements; each has one hyoid end (``node``) and one end on a fixed ANSYS
node (``anchor``; the anterior digastric ends on the mandible node 2756/3424, taken as fixed):
per side the anterior digastric, posterior digastric, sternohyoid, omohyoid, thyrohyoid and
thyrohyoid membrane (names from ``tongueIcp.2.mac``). Stiffness 25 N/m (paper), rest length =
initial length (ANSYS' real constants are not in the files).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .._sets import unique
from ..mesh import Mesh
from ..mesh.surface import TriangleSurface
from .ansys import read_elems, read_index_list, read_nodes
from .ansys_macros import parse_components, parse_fibers, parse_muscle_names
from .geometry import hex8_jacobians, orient_consistently, quads_to_triangles, tet4_volumes
from .icp_checks import check_attachments, check_counts, check_same_ids, check_used, map_ids
from .model import Anatomy, AnatomyError, SpringSet, TargetSurface, build_muscles

REQUIRED = ("CreateMuscles.mac", "Fibers.mac", "hyoid.node", "hyoid.elem", "tongueIcp.3.elem", "mandible.elem",
            "jawAttachments.txt", "hyoidAttachments.txt", "tongueIcp.2.mac")
STYLOID_IDS = (4042, 4037)  # mesh nodes 946 (y > 0), 947 (y < 0)
SPRING_NAMES = ("digastric_anterior", "digastric_posterior", "sternohyoid", "omohyoid", "thyrohyoid",
                "thyrohyoid_membrane")
CONTACT_MATS = {"hard_palate": 911, "soft_palate": 912, "mandible": 913}
TARGET_MATS = {"hard_palate": ("tongueIcp.3.elem", 921), "soft_palate": ("tongueIcp.3.elem", 932),
               "mandible": ("mandible.elem", 923)}
TONGUE_MAT, HYOID_MAT, MANDIBLE_MAT, SPRING_MAT = 1, 951, 933, 941  # MAT numbers of tongueIcp.3.elem
HYOID_MASS = 0.005  # kg, paper section 2.2.2 (used to set the hyoid density)


def resolve_icp_dir(directory) -> Path:
    """The folder holding the ICP geometry files; AnatomyError naming the path and missing file."""
    d = Path(directory).expanduser()
    if not d.is_dir():
        raise AnatomyError(f"ICP model directory {d} does not exist")
    for cand in (d, d / "geometry", d / "tongue3d" / "geometry"):
        if (cand / "CreateMuscles.mac").is_file() or (cand / "tongue.elem").is_file():
            d = cand
            break
    missing = [f for f in REQUIRED if not (d / f).is_file()]
    if not ((d / "tongue.node").is_file() and (d / "tongue.elem").is_file()):
        if not ((d / "tongueIcp.3.node").is_file() and (d / "tongueIcp.3.elem").is_file()):
            missing.insert(0, "tongue.node/tongue.elem (or tongueIcp.3.node/tongueIcp.3.elem)")
    if not ((d / "mandible.node").is_file() or (d / "tongueIcp.3.node").is_file()):
        missing.append("mandible.node (or tongueIcp.3.node)")
    if missing:
        raise AnatomyError(f"ICP model directory {d}: missing file(s) {', '.join(missing)}")
    return d


def parse_icp_file(path):
    """Parse one ICP file by its name (what :func:`read_icp_files` keeps for it); each file alone."""
    path = Path(path)
    name = path.name
    if name.endswith(".node"):
        return read_nodes(path)
    if name.endswith(".elem"):
        return read_elems(path)
    if name.endswith(".txt"):
        return read_index_list(path)
    if name == "Fibers.mac":
        return parse_fibers(path)
    if name == "CreateMuscles.mac":
        return parse_muscle_names(path), parse_components(path)
    if name.endswith(".mac"):
        return parse_components(path)
    raise AnatomyError(f"{path}: not an ICP model file this reader knows")


def icp_files(d: Path) -> list:
    """The names of the files :func:`load_icp` reads from the resolved folder ``d``."""
    d = Path(d)
    tongue = ["tongue.node", "tongue.elem"] if (d / "tongue.node").is_file() and (d / "tongue.elem").is_file() \
        else ["tongueIcp.3.node"]
    everything = "mandible.node" if (d / "mandible.node").is_file() else "tongueIcp.3.node"
    names = [everything] + tongue + list(REQUIRED)
    return list(dict.fromkeys(names))


def read_icp_files(d: Path) -> dict:
    """{file name: parsed content} of every file the model is assembled from (each parsed alone)."""
    return {name: parse_icp_file(Path(d) / name) for name in icp_files(d)}


def load_icp(directory, tissue_density: float = 1000.0, spring_stiffness: float = 25.0) -> Anatomy:
    """Read the ICP tongue + hyoid model from ``directory``; see the module docstring for numbering.

    tissue_density [kg/m^3] for the tongue; the hyoid density is set so that the hyoid weighs 5 g.
    Every file is parsed strictly and the files are checked against each other (counts, ids);
    AnatomyError names the file, line and item of the first problem. The assembled model is kept
    in a content-addressed on-disk cache (:mod:`.icp_cache`: keyed by the files' bytes, the folder,
    the parameters and the loader's code; ``TONGUE_FEM_CACHE_DIR=off`` turns it off): a hit gives
    the same arrays without reading the files again.
    """
    from .icp_cache import cached

    d = resolve_icp_dir(directory)
    return cached(d, icp_files(d), (tissue_density, spring_stiffness),
                  lambda: assemble_icp(d, read_icp_files(d), tissue_density, spring_stiffness))


def assemble_icp(d: Path, files: dict, tissue_density: float = 1000.0, spring_stiffness: float = 25.0) -> Anatomy:
    """The Anatomy from the parsed files of :func:`read_icp_files` (``d`` names them in messages)."""
    d = Path(d)
    # ------------------------------------------------------- all ANSYS nodes
    all_name = "mandible.node" if "mandible.node" in files else "tongueIcp.3.node"
    all_ids, all_xyz = files[all_name]
    gpos = dict(zip(all_ids.tolist(), range(len(all_ids))))

    def gxyz(aid, where):
        if aid not in gpos:
            raise AnatomyError(f"{where}: ANSYS node {aid} is not in {d / all_name}")
        return all_xyz[gpos[aid]]

    e3 = files["tongueIcp.3.elem"]
    mac2 = files["tongueIcp.2.mac"]
    # --------------------------------------------------------------- tongue
    if "tongue.elem" in files:
        t_ids, t_xyz = files["tongue.node"]
        t_el = files["tongue.elem"]
        t_el_path = d / "tongue.elem"
        check_same_ids(t_el, e3["id"][e3["mat"] == TONGUE_MAT], t_el_path,
                       f"the MAT {TONGUE_MAT} (tongue) elements of {d / 'tongueIcp.3.elem'}")
        check_used(t_ids, t_el["nodes"], d / "tongue.node", t_el_path)
    else:
        ids3, xyz3 = files["tongueIcp.3.node"]
        keep = e3["mat"] == TONGUE_MAT
        t_el = {k: (v[keep] if isinstance(v, np.ndarray) else v) for k, v in e3.items()}
        sel = np.isin(ids3, unique(t_el["nodes"]))
        t_ids, t_xyz = ids3[sel], xyz3[sel]
        t_el_path = d / "tongueIcp.3.elem"
    check_counts(mac2, d / "tongueIcp.2.mac", {"nbElementsTongue": (len(t_el["id"]), "tongue elements")}, t_el_path)
    check_counts(mac2, d / "tongueIcp.2.mac", {"nbNodesTongue": (len(t_ids), "tongue nodes")},
                 d / ("tongue.node" if "tongue.node" in files else "tongueIcp.3.node"))
    order = np.argsort(t_ids)
    t_ids, t_xyz = t_ids[order], t_xyz[order]
    n_t = len(t_ids)
    amap = {int(a): i for i, a in enumerate(t_ids)}  # ANSYS id -> mesh node
    for k, aid in enumerate(STYLOID_IDS):
        amap[aid] = n_t + k
    sty_xyz = np.array([gxyz(a, "styloid point") for a in STYLOID_IDS])

    def to_mesh(ids, where, lines=None):
        return map_ids(amap, ids, where, "a tongue, styloid or hyoid node", lines)

    hexc = map_ids(amap, t_el["nodes"], t_el_path, "a tongue node", t_el["line"], t_el["id"])
    nodes_tmp = np.concatenate([t_xyz, sty_xyz])
    J = hex8_jacobians(nodes_tmp, hexc)
    neg = np.all(J < 0, axis=1)
    hexc[neg] = hexc[neg][:, [3, 2, 1, 0, 7, 6, 5, 4]]  # tongueIcp.3.elem: faces reversed
    J = hex8_jacobians(nodes_tmp, hexc)
    if np.any(J <= 0):
        bad = int(np.argmin(J.min(1)))
        raise AnatomyError(f"{t_el_path}:{int(t_el['line'][bad])}: element {int(t_el['id'][bad])} has a non-positive "
                           f"Jacobian ({J[bad].min():.3e}) in either node order")
    elem_row = {int(e): i for i, e in enumerate(t_el["id"])}

    # ---------------------------------------------------------------- hyoid
    h_ids, h_xyz = files["hyoid.node"]
    h_el = files["hyoid.elem"]
    h_path = d / "hyoid.elem"
    check_same_ids(h_el, e3["id"][e3["mat"] == HYOID_MAT], h_path,
                   f"the MAT {HYOID_MAT} (hyoid) elements of {d / 'tongueIcp.3.elem'}")
    hpos = {int(a): i for i, a in enumerate(h_ids)}
    hl = map_ids(hpos, h_el["nodes"][:, [0, 1, 2, 4]], h_path, f"a node of {d / 'hyoid.node'}", h_el["line"], h_el["id"])
    check_used(h_ids, h_el["nodes"][:, [0, 1, 2, 4]], d / "hyoid.node", h_path)
    base = n_t + len(STYLOID_IDS)
    tet = hl + base
    # local hyoid ids -> global ANSYS ids through the MAT 951 elements of tongueIcp.3.elem
    g951 = {int(e): r for e, r in zip(e3["id"][e3["mat"] == HYOID_MAT], e3["nodes"][e3["mat"] == HYOID_MAT])}
    for eid, ln, row in zip(h_el["id"], h_el["line"], h_el["nodes"]):
        grow = g951[int(eid)]
        for lv, gv in zip(row[[0, 1, 2, 4]], grow[[0, 1, 2, 4]]):
            prev = amap.get(int(gv))
            loc = hpos[int(lv)] + base
            if prev is not None and prev != loc:
                raise AnatomyError(f"{h_path}:{ln}: element {eid} does not match tongueIcp.3.elem")
            amap[int(gv)] = loc
    nodes = np.concatenate([t_xyz, sty_xyz, h_xyz])
    vol = tet4_volumes(nodes, tet)
    flip = vol < 0
    tet[flip] = tet[flip][:, [0, 2, 1, 3]]
    if np.any(np.abs(vol) < 1e-18):
        k = int(np.argmin(np.abs(vol)))
        raise AnatomyError(f"{h_path}:{int(h_el['line'][k])}: element {int(h_el['id'][k])} is a degenerate "
                           "(zero-volume) tetrahedron")

    # ------------------------------------------------------------- muscles
    mac_path = d / "CreateMuscles.mac"
    names, ecomp = files["CreateMuscles.mac"]
    if len(names) != 21:
        raise AnatomyError(f"{mac_path}: expected 21 muscleName entries, found {len(names)}")
    bundles = {}
    for nm in names:
        ids = ecomp.get("ELEM", nm)
        lines = ecomp.lines[("ELEM", nm.upper())]
        bundles[nm] = map_ids(elem_row, ids, mac_path, f"an element of {t_el_path}", [lines[int(i)] for i in ids],
                              label=f"muscle {nm}: element")
    counts, chains, chain_lines = files["Fibers.mac"]
    if len(chains) != len(names):
        raise AnatomyError(f"{d / 'Fibers.mac'}: {len(chains)} muscles, CreateMuscles.mac names {len(names)}")
    fibers = {nm: [to_mesh(c, d / "Fibers.mac", chain_lines[i][j]) for j, c in enumerate(chains[i])]
              for i, nm in enumerate(names)}

    # ----------------------------------------------------------- node sets
    mac2_path = d / "tongueIcp.2.mac"
    sets = {}
    for key in ("TONGUE_FIXED_NODES", "INSERTIONS_TONGUE_HYOID"):
        ids = mac2.get("NODE", key)
        lines = mac2.lines[("NODE", key)]
        tongue_only = {int(a): i for a, i in amap.items() if i < n_t}
        sets[key] = map_ids(tongue_only, ids, mac2_path, f"a node of {d / 'tongue.node'}", [lines[int(i)] for i in ids],
                            label=f"component {key}: node")
    tongue_fixed, insertion = sets["TONGUE_FIXED_NODES"], sets["INSERTIONS_TONGUE_HYOID"]
    n_all = len(nodes)
    jaw = files["jawAttachments.txt"]
    hyo = files["hyoidAttachments.txt"]
    check_attachments(jaw, d / "jawAttachments.txt", base)
    check_attachments(hyo, d / "hyoidAttachments.txt", base)
    hyoid_nodes = np.arange(base, n_all, dtype=np.int64)
    tongue_nodes = np.arange(n_t, dtype=np.int64)
    styloid = np.arange(n_t, base, dtype=np.int64)
    mids = tongue_nodes[np.abs(t_xyz[:, 1]) < 1e-5]

    # ------------------------------------------------- contact and targets
    e3_path = d / "tongueIcp.3.elem"
    contact_nodes = {}
    for pair, mat in CONTACT_MATS.items():
        rows = np.flatnonzero(e3["mat"] == mat)
        if len(rows) == 0:
            raise AnatomyError(f"{e3_path}: no MAT {mat} elements (the tongue's contact faces with {pair})")
        sel = e3["nodes"][rows]
        ids = unique(sel[sel > 0])
        contact_nodes[pair] = unique(to_mesh(ids, e3_path))
    m_el = files["mandible.elem"]
    check_same_ids(m_el, e3["id"][e3["mat"] == MANDIBLE_MAT], d / "mandible.elem",
                   f"the MAT {MANDIBLE_MAT} (mandible) elements of {e3_path}")
    sources = {"tongueIcp.3.elem": e3, "mandible.elem": m_el}
    surfaces = {}
    for pair, (fn, mat) in TARGET_MATS.items():
        el = sources[fn]
        quads = el["nodes"][el["mat"] == mat][:, :4]
        if len(quads) == 0:
            raise AnatomyError(f"{d / fn}: no MAT {mat} shells for {pair}")
        uniq, inv = np.unique(quads, return_inverse=True)
        verts = np.array([gxyz(int(a), d / fn) for a in uniq])
        tri = quads_to_triangles(inv.reshape(quads.shape))
        surfaces[pair] = TargetSurface(pair, verts, _orient_toward(verts, tri, nodes[contact_nodes[pair]]))

    # -------------------------------------------------------------- springs
    sp_rows = np.flatnonzero(e3["mat"] == SPRING_MAT)
    if len(sp_rows) != 2 * len(SPRING_NAMES):
        raise AnatomyError(f"{e3_path}: {len(sp_rows)} MAT {SPRING_MAT} spring elements, the ICP model has "
                           f"{2 * len(SPRING_NAMES)} ({', '.join(SPRING_NAMES)} per side): the file is truncated or damaged")
    node, anchor, names_sp = [], [], []
    for k, r in enumerate(sp_rows):
        a, b = e3["nodes"][r, :2]
        ha, hb = amap.get(int(a), -1) >= base, amap.get(int(b), -1) >= base
        if ha == hb:
            raise AnatomyError(f"{e3_path}:{int(e3['line'][r])}: spring {a}-{b} needs exactly one hyoid end")
        h, other = (a, b) if ha else (b, a)
        node.append(amap[int(h)])
        p = gxyz(int(other), f"{e3_path}:{int(e3['line'][r])}")
        anchor.append(p)
        side = "L" if nodes[amap[int(h)], 1] < 0 else "R"
        names_sp.append(f"{SPRING_NAMES[k % len(SPRING_NAMES)]}_{side}")
    node = np.array(node, np.int64)
    anchor = np.array(anchor)
    rest = np.linalg.norm(nodes[node] - anchor, axis=1)
    springs = SpringSet(node, anchor, -np.ones(len(node), np.int64), np.full(len(node), spring_stiffness), rest,
                        names_sp)

    # ------------------------------------------------------------- the mesh
    cell_sets = {"tongue": {"hex8": np.arange(len(hexc))}, "hyoid": {"tet4": np.arange(len(tet))}}
    for nm, idx in bundles.items():
        cell_sets[nm] = {"hex8": idx}
    groups = {}
    for nm, idx in bundles.items():
        g = nm[:-2] if nm[-2:] in ("_L", "_R") else nm
        groups.setdefault(g, []).append(idx)
    for g, parts in groups.items():
        if g not in cell_sets:
            cell_sets[g] = {"hex8": unique(np.concatenate(parts))}
    node_sets = {"tongue": tongue_nodes, "hyoid": hyoid_nodes, "midsagittal": mids, "jaw_attachment": jaw,
                 "hyoid_attachment": hyo, "tongue_fixed": tongue_fixed, "hyoid_insertion": insertion,
                 "styloid": styloid}
    mesh = Mesh(nodes, {"hex8": hexc, "tet4": tet}, node_sets=node_sets, cell_sets=cell_sets)
    muscles = build_muscles(mesh, bundles, fibers)
    h_vol = float(tet4_volumes(nodes, tet).sum())
    rigid = np.union1d(hyoid_nodes, insertion)
    fixed = np.setdiff1d(np.concatenate([jaw, tongue_fixed, styloid]), rigid)
    info = {"directory": str(d), "n_hex_reordered": int(neg.sum()), "n_tet_flipped": int(flip.sum()),
            "fixed_also_rigid_removed": int(len(np.intersect1d(np.concatenate([jaw, tongue_fixed]), rigid))),
            "node_numbering": "0..945 tongue (ANSYS 1..946), 946/947 styloid (ANSYS 4042/4037), then hyoid",
            "mandible_surface": "MAT 923 of mandible.elem (contact zone: lower teeth and inner mandible)"}
    return Anatomy(mesh, muscles, springs, surfaces, contact_nodes, rigid, fixed, tissue_density,
                   HYOID_MASS / h_vol, f"icp:{d}", info)


def _orient_toward(verts: np.ndarray, tri: np.ndarray, tongue_pts: np.ndarray) -> np.ndarray:
    """Orient a shell's triangles consistently, then flip each edge-connected patch so that most of
    the tongue's contact nodes lie on the normal side of their closest triangle of that patch."""
    tri, comp = orient_consistently(tri)
    d, j = TriangleSurface(verts, tri, "tmp", check=False).signed_distance(tongue_pts)
    for c in unique(comp):
        m = comp[j] == c
        if m.any() and np.sum(np.sign(d[m])) < 0:
            tri[comp == c] = tri[comp == c][:, [0, 2, 1]]
    return tri
