"""Derive and check the landmark tables of ``crossmap/data/trackers.json`` with MediaPipe itself.

Each rig (``actor`` and ``tilly``, which carry the 40-site marker set, and the ICT-FaceKit face,
whose sites are the iBUG-68 landmarks ``lm00`` ... ``lm67``) is rendered with pyvista through a
pinhole camera in five head poses (yaw -12°, 0°, 12°; pitch -6°, 6°), MediaPipe Face Mesh (the
tool environment, ``make mediapipe``) tracks each render, and every landmark is put back on the
surface through the render's depth buffer and turned back into the rig's head frame. Then:

- **sites**: for each marker site, the landmark whose surface point lies nearest to it, averaged
  over the poses and the two characters; it is kept when that mean distance is within
  ``--tolerance`` mm (``--rigid-tolerance`` for head-rigid sites, which only anchor the head
  frame and never enter the solve's basis);
- **ibug68**: the same against the ICT face's ``lm<j>`` sites (how MediaPipe's mesh relates to
  iBUG-68; OpenFace's landmarks are iBUG-68);
- **openface sites**: iBUG landmark ``j`` on the characters is where its MediaPipe counterpart
  lands, so the sites within tolerance of it get ``of<j>``;
- **rigid**: of the anatomical candidates (nose bridge, inner eye corners, forehead), those
  MediaPipe moves by at most ``--rigid-motion`` mm (the median over the expressions: each
  control at weight 1, front view) although the surface there does not move at all;
- each character's embedding of every landmark (face and barycentric weights, found on renders
  with the jaw open so that the inner lips are apart), with which ``dam.actor.landmarks`` makes
  synthetic tracks, goes to ``dam/data/landmarks.json``.

    .venv/bin/python tools/tracker_tables.py [--ict PATH] [--write]

Prints the per-site distances (the table in ``benchmarks/RESULTS.md``); ``--write`` writes the
two JSON files.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from face_camera import face_camera, plotter, render, run_mediapipe, surface_points  # noqa: E402

from crossmap.characters import HEAD_RIGID_MARKERS, load_character  # noqa: E402
from crossmap.maths.rigid import rigid_transform  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
POSES = [(0, 0), (-12, 0), (12, 0), (0, -6), (0, 6)]          # (yaw, pitch) degrees
#: Anatomically rigid MediaPipe landmarks: nose bridge, eye corners, forehead, temples
RIGID_CANDIDATES = (168, 6, 197, 195, 133, 362, 33, 263, 10, 151, 9, 8, 108, 337, 109, 338, 67, 297, 127, 356)
#: left/right partners among them
RIGID_PAIRS = ((133, 362), (33, 263), (108, 337), (109, 338), (67, 297), (127, 356))
#: jawOpen of the renders the synthetic tracks' embedding is found on
OPEN_JAW = 0.4
#: OpenFace's head-rigid landmarks, chosen anatomically (OpenFace does not run here): the iBUG-68
#: nose ridge (27-30), nostril wings (31, 35) and eye corners (36, 39, 42, 45), wide enough a
#: set for the head's roll to be seen through the tracker's jitter
OPENFACE_RIGID = (27, 28, 29, 30, 31, 35, 36, 39, 42, 45)


CACHE: Path | None = None


def tracked(rig, weights=None, poses=POSES, key=None):
    """:func:`_tracked`, kept in ``CACHE/<key>.npz`` when a cache folder is given."""
    path = CACHE / f"{key}.npz" if CACHE is not None and key else None
    if path is not None and path.exists():
        with np.load(path) as z:
            return z["points"], None
    points, images = _tracked(rig, weights, poses)
    if path is not None:
        np.savez(path, points=points)
    return points, images


def _tracked(rig, weights=None, poses=POSES):
    """Per pose, the surface points under MediaPipe's 478 landmarks in the rig's head frame, (n_poses, 478, 3)
    (NaN off the mesh or where no face was found)."""
    camera = face_camera(rig)
    p, mesh = plotter(rig, camera)
    centre = np.asarray(camera.centre) - np.array([0.0, 0.0, 6.0])  # about the middle of the head
    V = rig.V if weights is None else rig.evaluate(weights)
    images, depths, rotations = [], [], []
    for yaw, pitch in poses:
        R = Rotation.from_euler("YX", [yaw, pitch], degrees=True).as_matrix()
        img, depth = render(p, mesh, (V - centre) @ R.T + centre)
        images.append(img)
        depths.append(depth)
        rotations.append(R)
    p.close()
    L = run_mediapipe(images)
    out = np.full(L.shape, np.nan)
    for k, (R, depth) in enumerate(zip(rotations, depths)):
        if np.isfinite(L[k]).all():
            out[k] = (surface_points(camera, depth, L[k]) - centre) @ R + centre
    return out, images


def mirror_map(P):
    """Landmark -> its mirror image's landmark, from points ``P (n, 3)`` of a face symmetric in x."""
    from scipy.spatial import cKDTree

    ok = np.isfinite(P).all(axis=1)
    idx = np.flatnonzero(ok)
    _, j = cKDTree(P[ok]).query(P[ok] * [-1.0, 1.0, 1.0])
    out = np.arange(len(P))
    out[idx] = idx[j]
    return out


def nearest(points, sites, labels, tolerance, mirror=None):
    """A one-to-one assignment of landmarks to sites minimizing the summed mean distance.

    ``points``: list of (n_poses, n_landmarks, 3) arrays (one per rig), ``sites`` the matching
    (n_sites, 3) arrays. With ``mirror`` (landmark -> mirror landmark) a ``_L`` site and its
    ``_R`` partner are scored together, so the table is symmetric. Returns per site (label,
    landmark, mean distance mm, per-rig distances mm, kept).
    """
    from scipy.optimize import linear_sum_assignment

    d = np.stack([np.stack([np.nanmean(np.linalg.norm(P - Q[s], axis=2), axis=0) for s in range(len(labels))])
                  for P, Q in zip(points, sites)])           # (rigs, sites, landmarks), cm
    d = np.where(np.isfinite(d), d, 1e3)
    cost = d.mean(axis=0)
    if mirror is not None:
        sym = cost.copy()
        where = {label: i for i, label in enumerate(labels)}
        for label, i in where.items():
            partner = label[:-2] + {"_L": "_R", "_R": "_L"}.get(label[-2:], label[-2:])
            if partner != label and partner in where:
                sym[i] = 0.5 * (cost[i] + cost[where[partner]][mirror])
        cost = sym
    rows_, cols = linear_sum_assignment(cost)
    rows = []
    for s, m in zip(rows_, cols):
        rows.append((labels[s], int(m), 10 * cost[s, m], 10 * d[:, s, m], 10 * cost[s, m] <= tolerance(labels[s])))
    return rows


def expression_motion(name, rig, candidates):
    """(n_candidates, n_controls) motion (mm) of each candidate landmark's surface point when the rig
    makes each control at weight 1 (front view; the surface there does not move), beyond the
    rigid motion of all candidates together (MediaPipe shifts its whole mesh a little with the
    expression; stabilization removes that)."""
    base, _ = tracked(rig, poses=[(0, 0)], key=f"{name}-front")
    out = np.zeros((len(candidates), rig.n_controls))
    for k in range(rig.n_controls):
        w = np.zeros(rig.n_controls)
        w[k] = 1.0
        P, _ = tracked(rig, w, poses=[(0, 0)], key=f"{name}-{rig.controls[k]}")
        # what a rigid head frame fitted to all candidates cannot remove
        R, t = rigid_transform(base[0, candidates], P[0, candidates])
        out[:, k] = 10 * np.linalg.norm(P[0, candidates] - (base[0, candidates] @ R.T + t), axis=1)
    return out


def embed(rig, w, points):
    """Face and barycentric weights of the closest surface points of ``points (n, 3)`` on ``rig`` posed
    at ``w``, off the mouth socket (a landmark of the inner lip seen through the open mouth would
    otherwise land inside it)."""
    from crossmap.core.rig import Rig
    from crossmap.markers.closest import _RigSurface

    posed = Rig(rig.evaluate(w), rig.F, rig.B, rig.controls, ranges=rig.ranges, regions=rig.regions, units=rig.units)
    outside = np.setdiff1d(np.arange(rig.n_verts), rig.regions.get("mouth_socket", []))
    faces, bary, _ = _RigSurface(posed, region=outside).embed(points)
    return faces, bary


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ict", default=str(ROOT.parent / "shared" / "external" / "ict-facekit"))
    ap.add_argument("--tolerance", type=float, default=5.0, help="mm, marker sites")
    ap.add_argument("--rigid-tolerance", type=float, default=8.0, help="mm, head-rigid sites")
    ap.add_argument("--rigid-motion", type=float, default=1.5,
                    help="mm, the median over the expressions of the motion MediaPipe gives a rigid landmark")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--cache", help="folder keeping MediaPipe's results between runs")
    args = ap.parse_args()
    global CACHE
    CACHE = Path(args.cache) if args.cache else None
    if CACHE is not None:
        CACHE.mkdir(parents=True, exist_ok=True)

    def tolerance(label):
        return args.rigid_tolerance if label in HEAD_RIGID_MARKERS else args.tolerance

    chars = {name: load_character(name) for name in ("actor", "tilly")}
    points = {name: tracked(rig, key=name)[0] for name, rig in chars.items()}
    for name, P in points.items():
        print(f"{name}: face found in {int(np.isfinite(P[:, 0, 0]).sum())} of {len(P)} poses")
    labels = chars["actor"].sites.labels
    mirror = mirror_map(points["actor"][0])
    rows = nearest([points[n] for n in chars], [chars[n].site_neutral() for n in chars], labels, tolerance, mirror)
    print("\n| site | MediaPipe landmark | mean distance (mm) | actor | tilly | kept |")
    print("|---|---|---|---|---|---|")
    for label, m, mean, per, ok in rows:
        print(f"| {label} | {m} | {mean:.2f} | {per[0]:.2f} | {per[1]:.2f} | {'yes' if ok else 'no'} |")
    sites = {f"mp{m}": label for label, m, _, _, ok in rows if ok}

    ibug, ibug_rows = {}, []
    if Path(args.ict).is_dir():
        from crossmap.io import load_rig

        ict = load_rig(args.ict)
        P_ict = tracked(ict, key="ict")[0]
        print(f"\nICT-FaceKit: face found in {int(np.isfinite(P_ict[:, 0, 0]).sum())} of {len(P_ict)} poses")
        lm = [label for label in ict.sites.labels if label.startswith("lm")]
        Q = ict.site_neutral()[[ict.sites.labels.index(label) for label in lm]]
        ibug_rows = nearest([P_ict], [Q], lm, lambda _: args.tolerance)
        print("\n| iBUG site | MediaPipe landmark | distance (mm) | kept |")
        print("|---|---|---|---|")
        for label, m, mean, _, ok in ibug_rows:
            print(f"| {label} | {m} | {mean:.2f} | {'yes' if ok else 'no'} |")
        ibug = {f"mp{m}": label for label, m, _, _, ok in ibug_rows if ok}
    # OpenFace: iBUG landmark j on the characters is where its MediaPipe counterpart lands
    of_sites = {}
    if ibug_rows:
        counterpart = {int(label[2:]): m for label, m, _, _, ok in ibug_rows if ok}
        js = sorted(counterpart)
        proxy = [P[:, [counterpart[j] for j in js]] for P in (points[n] for n in chars)]
        of_rows = nearest(proxy, [chars[n].site_neutral() for n in chars], labels, tolerance)
        print("\n| site | iBUG-68 (OpenFace) landmark | mean distance (mm) | kept |")
        print("|---|---|---|---|")
        for label, k, mean, _, ok in sorted(of_rows, key=lambda r: r[2]):
            print(f"| {label} | {js[k]} | {mean:.2f} | {'yes' if ok else 'no'} |")
            if ok:
                of_sites[f"of{js[k]}"] = label
    motion = np.concatenate([expression_motion(n, rig, list(RIGID_CANDIDATES)) for n, rig in chars.items()], axis=1)
    shapes = [f"{n}:{c}" for n, rig in chars.items() for c in rig.controls]
    median = np.median(motion, axis=1)
    passed = {m for m, med in zip(RIGID_CANDIDATES, median) if med <= args.rigid_motion}
    partner = {a: b for pair in RIGID_PAIRS for a, b in (pair, pair[::-1])}
    rigid = [m for m in RIGID_CANDIDATES if m in passed and partner.get(m, m) in passed]  # both sides or neither
    print("\n| rigid candidate | median non-rigid motion over the expressions (mm) | largest (mm) | at | kept |")
    print("|---|---|---|---|---|")
    for m, med, row in zip(RIGID_CANDIDATES, median, motion):
        at = shapes[int(np.nanargmax(row))] if np.isfinite(row).any() else "-"
        why = "" if m in rigid or m not in passed else f" (partner {partner[m]} is not)"
        print(f"| {m} | {med:.2f} | {np.nanmax(row) if np.isfinite(row).any() else np.nan:.2f} | {at} | "
              f"{'yes' if m in rigid else 'no' + why} |")
    if args.write:
        table = {
            "format": "crossmap-tracker-tables", "format_version": 1,
            "derived_by": "tools/tracker_tables.py",
            "mediapipe": {"sites": dict(sorted(sites.items(), key=lambda kv: int(kv[0][2:]))),
                          "ibug68": dict(sorted(ibug.items(), key=lambda kv: int(kv[0][2:]))),
                          "rigid": [f"mp{m}" for m in rigid]},
            "openface": {"sites": dict(sorted(of_sites.items(), key=lambda kv: int(kv[0][2:]))),
                         "ibug68": {f"of{j}": f"lm{j:02d}" for j in range(68)},
                         "rigid": [f"of{j}" for j in OPENFACE_RIGID]},
        }
        out = ROOT / "crossmap" / "data" / "trackers.json"
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
        doc = {"format": "dam-actor-landmarks", "format_version": 1, "derived_by": "tools/tracker_tables.py",
               "ibug68_from_mediapipe": {str(int(label[2:])): m for label, m, _, _, ok in ibug_rows}}
        for name, rig in chars.items():
            # on a closed mouth the inner-lip landmarks of both lips meet at the seam, so the
            # embedding is found with the jaw open (a face and barycentric weights hold at any pose)
            w = rig.weights(jawOpen=OPEN_JAW)
            opened, _ = tracked(rig, w, key=f"{name}-open")
            faces, bary = embed(rig, w, np.nanmean(opened, axis=0))
            doc[name] = {"faces": faces.tolist(), "bary": np.round(bary, 6).tolist()}
        (ROOT / "dam" / "data" / "landmarks.json").write_text(json.dumps(doc) + "\n", encoding="utf-8")
        print(f"\nwrote {out} and dam/data/landmarks.json")


if __name__ == "__main__":
    main()
