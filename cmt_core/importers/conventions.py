"""How another project's hand model maps onto a cmt hand, found by forward kinematics.

Two models of the same hand differ in joint names, order, signs, zero positions and in
where their root frame sits. Names are no guide (DexGraspNet's ``FFJ3`` is the index
finger's sideways joint, cmt's ``FFJ3`` its flexion), so the mapping is read from the
kinematics alone (:func:`derive_mapping`):

1. both models at zero joints: every joint's axis line (anchor and direction) in its
   model's root frame (theirs from their MJCF, :mod:`.mjcf`; cmt's from its URDF);
2. a first guess of the root transform puts the two palms on each other (the palm is the
   body where the five finger chains branch);
3. joints are paired one to one by how well their axis lines coincide (distance between
   the lines and angle between the directions; an optimal assignment), the root transform
   is refitted by least squares on the paired lines, and both steps repeat until the
   pairing no longer changes;
4. a pair's sign is that of the dot product of the two directions; its zero offset is the
   angle about the axis between the two models' directions from the joint's anchor to the
   next point down the chain (the next joint's anchor off the axis, or the end link's
   centre of mass against cmt's tip link), each in its own model.

The result is a table (JSON, ``tables/<dataset>_<hand>.json``) with, per cmt joint, the
source joint, the sign and the offset (``q_cmt = sign * q_theirs + offset``), the joints cmt
has and they do not (fixed at a value), and the transform from their root frame to cmt's
root frame. :func:`load_mapping` reads such a table, :func:`map_joints` and
:func:`their_root_to_cmt_root` apply it. ``tools/importers/derive_tables.py`` writes the
tables from the datasets' own hand models; ``tests/test_importers.py`` checks that their
forward kinematics and cmt's then agree on every link origin and fingertip.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CmtError
from .mjcf import MjcfModel, quat_matrix

TABLES = Path(__file__).resolve().parent / "tables"


@dataclass
class JointMap:
    """The table of one dataset's hand model against one cmt hand."""

    dataset: str
    hand: str
    model: str  #: file name of their hand model
    joints: dict[str, dict]  #: cmt joint -> {"source", "sign", "offset"} or {"value"}
    root: np.ndarray  #: (4, 4) cmt's root frame in their root frame
    source_order: list[str]  #: their joints in their model's (tree) order
    notes: dict

    def to_dict(self) -> dict:
        from ..rotations import matrix_to_quaternion
        import torch

        q = matrix_to_quaternion(torch.as_tensor(self.root[:3, :3], dtype=torch.float64)[None])[0].tolist()
        return {
            "dataset": self.dataset,
            "hand": self.hand,
            "model": self.model,
            "q_cmt": "sign * q_source + offset (radians)",
            "root": {"what": "cmt's root frame in their root frame", "translation": [round(float(v), 7) for v in self.root[:3, 3]],
                     "quaternion_wxyz": [round(float(v), 9) for v in q]},
            "source_order": list(self.source_order),
            "joints": self.joints,
            "notes": self.notes,
        }


def load_mapping(dataset: str, hand: str = "shadowhand") -> JointMap:
    """The recorded table of ``dataset``'s hand model against cmt's ``hand``."""
    path = TABLES / f"{dataset}_{hand}.json"
    if not path.is_file():
        known = sorted(p.stem for p in TABLES.glob("*.json"))
        raise CmtError(f"no joint mapping for {dataset} onto {hand}; known: {', '.join(known)}")
    raw = json.loads(path.read_text())
    T = np.eye(4)
    T[:3, :3] = quat_matrix(raw["root"]["quaternion_wxyz"])
    T[:3, 3] = raw["root"]["translation"]
    return JointMap(raw["dataset"], raw["hand"], raw["model"], raw["joints"], T, raw["source_order"], raw.get("notes", {}))


def map_joints(mapping: JointMap, source: dict[str, float]) -> dict[str, float]:
    """cmt joint values by name from their joint values by name (every source joint needed)."""
    out = {}
    for name, rule in mapping.joints.items():
        if "value" in rule:
            out[name] = float(rule["value"])
            continue
        if rule["source"] not in source:
            raise CmtError(f"the grasp has no value for {rule['source']!r} (needed for cmt's {name})")
        out[name] = float(rule["sign"]) * float(source[rule["source"]]) + float(rule["offset"])
    return out


def their_root_to_cmt_root(mapping: JointMap, their_root: np.ndarray) -> np.ndarray:
    """(…, 4, 4) cmt root poses from their root poses (same world frame)."""
    return np.asarray(their_root) @ mapping.root


# ---------------------------------------------------------------------- derivation
def cmt_zero_frames(hand) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, np.ndarray], object]:
    """cmt's joints' (anchor, axis) and links' (4, 4) frames at zero joints, root at identity."""
    import torch

    from ..hands.description import parse_urdf

    facts = parse_urdf(hand.urdf_path())
    pose = hand.make_pose(torch.zeros(1, 3, dtype=hand.dtype), torch.eye(3, dtype=hand.dtype)[None],
                          torch.zeros(1, hand.num_joints, dtype=hand.dtype))
    T = hand.link_transforms(pose)[0].detach().double().cpu().numpy()
    links = {n: T[i] for i, n in enumerate(hand.link_names)}
    joints = {}
    for j in facts.joints:
        if j.type in ("revolute", "continuous", "prismatic") and j.child in links:
            F = links[j.child]
            joints[j.name] = (F[:3, 3].copy(), F[:3, :3] @ np.asarray(j.axis))
    return joints, links, facts


def _line_cost(a1, d1, a2, d2) -> float:
    """Distance between two axis lines (each anchor to the other line, metres), their angle,
    and a fifth of the distance between the anchors (collinear lines of two fingers, like
    the index and ring flexion axes, are told apart by where their anchors sit)."""
    def to_line(p, a, d):
        v = p - a
        return float(np.linalg.norm(v - (v @ d) * d))

    cos = abs(float(d1 @ d2))
    return to_line(a1, a2, d2) + to_line(a2, a1, d1) + 2.0 * (1.0 - min(cos, 1.0)) + 0.2 * float(np.linalg.norm(a1 - a2))


def _branch_body(model: MjcfModel) -> int:
    """Index of the body with the most joint-carrying child chains (the palm)."""
    counts = [0] * len(model.bodies)
    for b in model.bodies:
        if b.parent >= 0:
            counts[b.parent] += 1
    return int(np.argmax(counts))


def _branch_link(facts) -> str:
    from collections import Counter

    c = Counter(j.parent for j in facts.joints if j.type != "fixed")
    return c.most_common(1)[0][0]


def _fit_root(pairs, theirs, ours, X0: np.ndarray) -> np.ndarray:
    """Rigid X (cmt root in their frame) mapping cmt's paired lines onto theirs: robust least
    squares (Cauchy loss, 0.2 mm scale), so that a finger one model places differently does not
    tilt the palm."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    def unpack(x):
        X = X0.copy()
        X[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix() @ X0[:3, :3]
        X[:3, 3] = X0[:3, 3] + x[3:]
        return X

    def residuals(x):
        X = unpack(x)
        res = []
        for t, c in pairs:
            at, dt = theirs[t]
            ac, dc = ours[c]
            a = X[:3, :3] @ ac + X[:3, 3]
            d = X[:3, :3] @ dc
            v = a - at
            res.extend(v - (v @ dt) * dt)  # cmt anchor onto their line
            res.extend(0.02 * (d * np.sign(d @ dt) - dt))  # directions
        return np.asarray(res)

    sol = least_squares(residuals, np.zeros(6), loss="cauchy", f_scale=2e-4)
    return unpack(sol.x)


def derive_mapping(model: MjcfModel, hand, dataset: str, fixed: dict[str, float] | None = None) -> JointMap:
    """The mapping of ``model`` onto cmt's ``hand`` by forward kinematics (module docstring).

    ``fixed``: values of cmt joints that have no counterpart (default: whatever is left
    over after the pairing, at 0).
    """
    from scipy.optimize import linear_sum_assignment

    ours, links, facts = cmt_zero_frames(hand)
    theirs = model.joint_frames()
    their_names = list(model.joint_names)
    cmt_names = [n for n in hand.joint_names if n in ours]
    F_their = model.forward()
    palm = F_their[_branch_body(model)]
    X = palm @ np.linalg.inv(links[_branch_link(facts)])  # cmt root in their frame, palms together
    pairs: list[tuple[str, str]] = []
    for _ in range(10):
        cost = np.zeros((len(their_names), len(cmt_names)))
        for i, t in enumerate(their_names):
            at, dt = theirs[t]
            for k, c in enumerate(cmt_names):
                ac, dc = ours[c]
                cost[i, k] = _line_cost(at, dt, X[:3, :3] @ ac + X[:3, 3], X[:3, :3] @ dc)
        rows, cols = linear_sum_assignment(cost)
        new = [(their_names[r], cmt_names[c]) for r, c in zip(rows, cols)]
        X = _fit_root(new, theirs, ours, X)
        if new == pairs:
            break
        pairs = new
    pair_of = dict(pairs)  # theirs -> cmt
    # residual per pair, for the record
    joints: dict[str, dict] = {}
    worst = 0.0
    their_child = _their_downstream(model)
    cmt_down = _cmt_downstream(facts)
    for t, c in pairs:
        at, dt = theirs[t]
        ac = X[:3, :3] @ ours[c][0] + X[:3, 3]
        dc = X[:3, :3] @ ours[c][1]
        sign = 1.0 if float(dt @ dc) > 0 else -1.0
        worst = max(worst, _line_cost(at, dt, ac, dc))
        # zero offset: angle (about their axis) from their next point down the chain to cmt's
        p_their, p_cmt = _next_points(t, c, their_child, cmt_down, pair_of, theirs, ours, F_their, model, links, X)
        offset = 0.0
        if p_their is not None and p_cmt is not None:
            u = p_their - at  # each model's own anchor: a finger one model puts 2 mm aside
            w = p_cmt - ac  # is no rotation
            u = u - (u @ dt) * dt
            w = w - (w @ dt) * dt
            if np.linalg.norm(u) > 1e-3 and np.linalg.norm(w) > 1e-3:
                # cmt's link sits at angle phi (about their axis) from theirs at zero joints;
                # q_cmt = sign * q_theirs + offset with offset = -phi expressed on cmt's axis
                phi = float(np.arctan2(dt @ np.cross(u, w), u @ w))
                offset = -phi * sign
        joints[c] = {"source": t, "sign": sign, "offset": round(offset, 4)}
    for c in hand.joint_names:
        if c not in joints:
            joints[c] = {"value": float((fixed or {}).get(c, 0.0))}
    ordered = {c: joints[c] for c in hand.joint_names}
    return JointMap(dataset, hand.name, model.path.name, ordered, X, their_names,
                    {"worst_line_mismatch_m": round(worst, 5)})


def _their_downstream(model: MjcfModel) -> dict[str, list[int]]:
    """Their joint name -> indices of the bodies below it (its own body first, depth first)."""
    children: dict[int, list[int]] = {i: [] for i in range(len(model.bodies))}
    for i, b in enumerate(model.bodies):
        if b.parent >= 0:
            children[b.parent].append(i)

    def subtree(i):
        out = [i]
        for c in children[i]:
            out.extend(subtree(c))
        return out

    return {j.name: subtree(i) for i, b in enumerate(model.bodies) for j in b.joints}


def _cmt_downstream(facts) -> dict[str, list[str]]:
    """cmt joint name -> links below it (its child first, depth first)."""
    kids: dict[str, list] = {}
    for j in facts.joints:
        kids.setdefault(j.parent, []).append(j)

    def subtree(link):
        out = [link]
        for j in kids.get(link, []):
            out.extend(subtree(j.child))
        return out

    return {j.name: subtree(j.child) for j in facts.joints}


def _next_points(t, c, their_child, cmt_down, pair_of, theirs, ours, F_their, model, links, X):
    """Their and cmt's next point down the chain off the axis of ``t``/``c`` (their frame)."""
    at, dt = theirs[t]

    def off_axis(p):
        v = p - at
        return np.linalg.norm(v - (v @ dt) * dt) > 0.005

    to_their = lambda p: X[:3, :3] @ p + X[:3, 3]  # noqa: E731
    for b in their_child[t][1:]:
        for j in model.bodies[b].joints:
            if j.name in pair_of and off_axis(theirs[j.name][0]):
                return theirs[j.name][0], to_their(ours[pair_of[j.name]][0])
    # an end link: their centre of mass against cmt's farthest link origin below the joint
    last = model.bodies[their_child[t][-1]]
    com = last.points.get("inertial")
    if com is None:
        return None, None
    p = F_their[their_child[t][-1]][:3, :3] @ com + F_their[their_child[t][-1]][:3, 3]
    far = max(cmt_down[c], key=lambda l: np.linalg.norm(links[l][:3, 3] - ours[c][0]))
    return p, to_their(links[far][:3, 3])


# ---------------------------------------------------------------------- checking
def carrying_links(model: MjcfModel, mapping: JointMap, facts) -> list[str]:
    """The cmt link that carries each of their bodies: the child link of the cmt joint paired
    with the last joint above the body (the palm link for bodies above every joint)."""
    child_of = {j.name: j.child for j in facts.joints}
    cmt_of = {rule["source"]: name for name, rule in mapping.joints.items() if "source" in rule}
    out: list[str] = []
    for b in model.bodies:
        if b.joints:
            out.append(child_of[cmt_of[b.joints[-1].name]])
        elif b.parent >= 0:
            out.append(out[b.parent])
        else:
            out.append(_branch_link(facts))
    return out


def fk_disagreement(model: MjcfModel, mapping: JointMap, hand, their_joints: list[dict[str, float]]) -> dict:
    """How far apart the two models put the hand's links and fingertips, in metres.

    For every pose (their joint values by name) both models are posed, cmt's through the
    table and with its root at ``mapping.root``, and compared where both models have the
    same thing:

    - **link origins**: each of their bodies against the cmt link that carries it
      (:func:`carrying_links`), absolute positions. Where the two models put a joint's
      anchor at different places *along* the same axis (cmt's little-finger metacarpal
      frame sits 28 mm down the axis from DexGraspNet's), the body's origin is compared
      as a point of cmt's link (its place found at zero joints), since an anchor along an
      axis is a convention, not a position;
    - **fingertips**: each of cmt's tip links (fixed to a distal link) against the same
      point of their distal body: cmt's offset of the tip in its distal link, carried over
      by the constant rotation between the two distal frames at zero joints.

    Returns ``{"links": {body: worst m}, "fingertips": {tip link: worst m}, "worst": m}``.
    """
    import torch

    _, links0, facts = cmt_zero_frames(hand)
    carry = carrying_links(model, mapping, facts)
    F0 = model.forward()
    X = mapping.root
    link_index = {n: k for k, n in enumerate(hand.link_names)}
    along_axis = {}
    for i, b in enumerate(model.bodies):
        L0 = X @ links0[carry[i]]
        if np.linalg.norm(F0[i][:3, 3] - L0[:3, 3]) > 0.005:
            along_axis[i] = (np.linalg.inv(L0) @ np.append(F0[i][:3, 3], 1.0))[:3]
    tips = []
    for j in facts.joints:
        if j.type == "fixed" and j.parent in carry and not any(k.parent == j.child for k in facts.joints):
            i = max(k for k, c in enumerate(carry) if c == j.parent)  # their deepest body on that link
            C = F0[i][:3, :3].T @ (X @ links0[j.parent])[:3, :3]
            tips.append((j.child, i, C @ np.asarray(j.origin)[:3, 3]))
    links = {b.name: 0.0 for b in model.bodies}
    fingertips = {t[0]: 0.0 for t in tips}
    for q in their_joints:
        F = model.forward(q)
        cmt_q = map_joints(mapping, q)
        pose = hand.make_pose(torch.zeros(1, 3, dtype=hand.dtype), torch.eye(3, dtype=hand.dtype)[None],
                              hand.joints_from_dict(cmt_q, check_limits=False)[None])
        T = X @ hand.link_transforms(pose)[0].detach().double().cpu().numpy()
        for i, b in enumerate(model.bodies):
            L = T[link_index[carry[i]]]
            ours = L[:3, 3] if i not in along_axis else L[:3, :3] @ along_axis[i] + L[:3, 3]
            links[b.name] = max(links[b.name], float(np.linalg.norm(F[i][:3, 3] - ours)))
        for name, i, local in tips:
            theirs = F[i][:3, :3] @ local + F[i][:3, 3]
            fingertips[name] = max(fingertips[name], float(np.linalg.norm(theirs - T[link_index[name]][:3, 3])))
    return {"links": links, "fingertips": fingertips, "worst": max([*links.values(), *fingertips.values()])}


def random_source_poses(model: MjcfModel, n: int, seed: int = 0) -> list[dict[str, float]]:
    """``n`` uniformly random joint vectors within their model's limits (by name)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = {}
        for j in model.joints:
            lo, hi = j.range if j.range is not None else (-np.pi, np.pi)
            q[j.name] = float(rng.uniform(lo, hi))
        out.append(q)
    return out
