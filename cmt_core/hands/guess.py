"""A hand description guessed from a URDF's kinematic tree (``cmt hands new``).

The guess, each step recorded in :attr:`HandGuess.reasons`:

- **palm**: walking down from the root, the first link from which two or more branches
  with moving joints leave (a forearm and a wrist above it carry no part). A branch that
  moves by one joint and ends there is a palm flap (palm), not a finger;
- **fingers**: each other branch, followed to its leaf along the child with the most moving
  joints; a branch that forks into two or more chains with moving joints (a palm flap that
  carries the ring and little fingers) is palm down to the fork, each chain a finger;
- **phalanges**: along a finger, links are grouped into segments: a link fixed to its parent
  without collision, or a joint within 3 mm of the previous one (a knuckle's two axes),
  stays in the segment; a segment without geometry joins its neighbour. A finger's leading
  segments that do not turn about its flexion axis (a swivel, a metacarpal) are palm. Then
  the last three segments are distal, middle and proximal (two: proximal and distal; one:
  distal); earlier ones are palm, or thumb proximal on the thumb (as in MANO, whose thumb
  proximal part is the metacarpal);
- **thumb**: the finger whose flexion axis (its last joint that moves geometry) is least
  parallel to the other fingers'; where the axes do not tell, the one finger that points
  against the others (base to tip; a fixed finger facing two across the palm), else the
  finger whose base lies furthest from the others' (it opposes them);
- **finger names**: the others in order across the palm from the thumb side: index,
  middle, ring, little;
- **palm frame**: ``finger`` the mean direction from each finger's first flexing joint to its distal
  joint; ``normal`` the direction the fingertips move when the fingers flex (towards a held
  object), or ``finger`` itself where the fingers close from all sides or against a thumb
  across the palm (they grip above the palm; ``finger`` then points to the thumb);
  ``centre`` the palm surface point facing ``normal`` nearest the palm's centroid;
- **handedness**: a right hand has its thumb on the ``finger x normal`` side; a thumb midway
  between the other fingers (a symmetric hand) has none;
- **fingertips**: on each distal segment's collision, the point within 5 mm of its far end
  that lies furthest in the direction the fingertip moves when it flexes (the pad).

Lengths in metres, in the root frame at the open pose (every joint 0, clamped to its limits).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..errors import DescriptionError
from ..parts import PART_IDS
from .articulated import Keypoint
from .description import HandDescription, UrdfFacts, parse_urdf
from .model import PalmFrame
from .primitives import sample_primitive_surface

#: a joint closer than this (m) to the previous one starts no new segment (a knuckle)
KNUCKLE_GAP = 0.003
#: fingertip candidates lie within this distance (m) of the distal segment's far end
TIP_SETBACK = 0.005
#: a joint whose axis has |cos| above this with the finger's last joint axis flexes the finger
FLEX_COS = 0.7
#: fingers' flexion axes whose mean |cos| differ by less than this do not tell the thumb
AXIS_TIE = 0.15
#: a thumb whose tip moves against the others' (cos below minus this) grips above the palm
OPPOSED_COS = 0.7
#: a thumb base within this distance (m) of the others' middle, across the palm, gives no handedness
HANDED_GAP = 0.005
#: non-thumb finger names, from the thumb side across the palm
FINGER_ORDER = ("index", "middle", "ring", "little")


@dataclass
class FingerGuess:
    """One finger: its chain of links, segments and canonical parts."""

    name: str
    chain: list[str]
    segments: list[list[str]]
    parts: dict[str, str]
    base: np.ndarray  #: (3,) world position of the first joint, open pose
    axis: np.ndarray  #: (3,) world axis of the last moving joint
    flexes: list[bool] = field(default_factory=list)  #: per segment: turns about ``axis``
    flex_link: str = ""  #: the link moved by the finger's last joint that moves geometry
    tip_link: str = ""
    tip_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flex_base: np.ndarray | None = None  #: (3,) world position of the first joint that flexes it


@dataclass
class HandGuess:
    """A guessed description plus the reasons for each choice."""

    name: str
    urdf: Path
    palm_link: str
    fingers: list[FingerGuess]
    link_parts: dict[str, str]
    open_pose: dict[str, float]
    palm: PalmFrame | None = None
    keypoints: list[Keypoint] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)
    fitted: dict[str, dict] = field(default_factory=dict)
    surface_points: int = 1024

    def description(self, path: Path | None = None) -> HandDescription:
        """The guess as a :class:`HandDescription` (``path``: where its TOML would live)."""
        return HandDescription(
            path=path or self.urdf.with_suffix(".toml"),
            name=self.name,
            urdf=self.urdf,
            link_parts={l: PART_IDS[p] for l, p in self.link_parts.items()},
            keypoints=tuple(self.keypoints),
            palm=self.palm,
            open_pose=dict(self.open_pose),
            surface_points=self.surface_points,
            fitted=dict(self.fitted),
        )

    def to_toml(self, urdf_name: str) -> str:
        """The description file text (format: :mod:`cmt_core.hands.description`)."""
        q = json.dumps  # a JSON string is a TOML basic string: dotted link names stay one key

        def vec(v):
            return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"

        lines = [
            f"# cmt description of {self.name}, guessed by `cmt hands new` from {urdf_name}.",
            "# Format: cmt_core.hands.description. Metres and radians, root frame, open pose.",
            "# Check it against the picture (`cmt hands show NAME --picture hand.png`) and edit freely.",
            "#",
            *(f"# {r}" for r in self.reasons),
            "",
            f"name = {q(self.name)}",
            f"urdf = {q(urdf_name)}",
            f"surface_points = {self.surface_points}",
            "",
            "# link -> canonical part; links not listed collide but carry no surface points",
            "[links]",
            *(f"{q(l)} = {q(p)}" for l, p in self.link_parts.items()),
            "",
            "# every joint 0, clamped into its limits",
            "[open_pose]",
            *(f"{q(j)} = {v:.6g}" for j, v in self.open_pose.items()),
            "",
            "# centre on the palm's inner surface; normal out of the palm; finger from wrist to tips",
            "[palm]",
            f"centre = {vec(self.palm.centre)}",
            f"normal = {vec(self.palm.normal)}",
            f"finger = {vec(self.palm.finger)}",
        ]
        for k in self.keypoints:
            lines += ["", "[[keypoints]]", f"name = {q(k.name)}", f"link = {q(k.link)}", f"xyz = {vec(k.xyz)}"]
            if k.fingertip:
                lines.append("fingertip = true")
        if self.fitted:
            lines += ["", "# collision primitives fitted to the meshes of these links (written into the URDF)", "[fitted]"]
            for link, rec in self.fitted.items():
                body = ", ".join(f"{k} = {q(v) if isinstance(v, str) else v if isinstance(v, int) else round(float(v), 2)}"
                                 for k, v in rec.items())
                lines.append(f"{q(link)} = {{ {body} }}")
        return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- the tree
def _tree(facts: UrdfFacts):
    children: dict[str, list[str]] = {l: [] for l in facts.links}
    joint_of = {}
    for j in facts.joints:
        children[j.parent].append(j.child)
        joint_of[j.child] = j
    moving_below: dict[str, int] = {}

    def count(link):  # moving joints in the subtree below ``link`` (its own joint excluded)
        if link not in moving_below:
            moving_below[link] = sum(count(c) + (joint_of[c].type != "fixed") for c in children[link])
        return moving_below[link]

    for l in facts.links:
        count(l)
    return children, joint_of, moving_below


def _segments(chain: list[str], joint_of, has_geometry: set[str]) -> list[list[str]]:
    """Segments of a finger chain. A link stays in the previous link's segment when it is
    fixed to it without collision geometry (a tip frame), or when its joint lies within
    :data:`KNUCKLE_GAP` of the previous one (a knuckle's two axes). A link fixed to its
    parent with geometry of its own starts a segment: a rigid phalanx split in two links
    (Inspire's intermediate and distal) carries two canonical parts. A segment without
    geometry joins its neighbour."""
    segments = [[chain[0]]]
    for link in chain[1:]:
        j = joint_of[link]
        gap = float(np.linalg.norm(np.asarray(j.origin)[:3, 3]))
        if (j.type == "fixed" and link not in has_geometry) or gap < KNUCKLE_GAP:
            segments[-1].append(link)
        else:
            segments.append([link])
    # a segment without collision geometry (a sensor frame on its own joint) is no phalanx:
    # it joins the segment before it (the first one, the segment after it)
    merged: list[list[str]] = []
    for seg in segments:
        if merged and (not has_geometry & set(seg) or not has_geometry & set(merged[-1])):
            merged[-1] += seg
        else:
            merged.append(list(seg))
    return merged


def _segment_parts(segments: list[list[str]], finger: str, flexes: list[bool]) -> dict[str, str]:
    """Canonical part of each link of a finger's segments.

    flexes: per segment, whether one of its joints turns about the finger's flexion axis.
    A finger's leading segments that do not flex (a swivel or a metacarpal) belong to the
    palm; then the last three segments are distal, middle and proximal (two: proximal and
    distal), earlier ones palm. For the thumb earlier segments are thumb proximal.
    """
    extra = "thumb_proximal" if finger == "thumb" else "palm"
    lead = 0
    if finger != "thumb":
        while lead < len(segments) - 1 and not flexes[lead]:
            lead += 1
    phalanges = segments[lead:]
    n = len(phalanges)
    names = {1: ["distal"], 2: ["proximal", "distal"]}.get(n, ["proximal", "middle", "distal"])
    out = {}
    for seg in segments[:lead]:
        for link in seg:
            out[link] = extra
    for i, seg in enumerate(phalanges):
        k = i - (n - len(names))
        part = extra if k < 0 else f"{finger}_{names[k]}"
        for link in seg:
            out[link] = part
    return out


def find_palm(facts: UrdfFacts, where: str = "the URDF") -> tuple[str, list[str], list[str], list[str]]:
    """The palm link, the links above it, its finger branches and its palm flaps.

    Walking down from the root, the palm is the first link from which two or more branches
    with moving joints leave. A branch that moves by one joint and ends there (a palm flap
    that swings with the thumb) is not a finger, as long as two branches with longer chains
    remain. Returns ``(palm, above, fingers, flaps)``: link names.
    """
    children, joint_of, moving_below = _tree(facts)
    node, above = facts.root_link, []
    while True:
        branches = [c for c in children[node] if moving_below[c] + (joint_of[c].type != "fixed") > 0]
        if len(branches) >= 2:
            break
        if not branches:
            raise DescriptionError(
                f"{where}: no link, from the root {facts.root_link!r} down, has two or more moving branches, so no fingers "
                "were found; "
                "write the description by hand (cmt_core.hands.description)"
            )
        above.append(node)
        node = branches[0]
    long = [c for c in branches if moving_below[c] + (joint_of[c].type != "fixed") >= 2]
    if len(long) >= 2:
        return node, above, long, [c for c in branches if c not in long]
    return node, above, branches, []


def split_forks(facts: UrdfFacts, branches: list[str]) -> tuple[list[str], list[str]]:
    """Finger roots and palm links of the palm's branches: a branch that forks into two or more
    chains with moving joints each (a palm flap carrying the ring and little fingers) is palm
    down to the fork, and each chain below it is a finger (forks below forks alike).
    Returns ``(finger roots, palm links)``."""
    children, joint_of, moving_below = _tree(facts)

    def weight(c):
        return moving_below[c] + (joint_of[c].type != "fixed")

    roots, palm = [], []
    stack = list(branches)
    while stack:
        root = stack.pop(0)
        trunk, node = [root], root
        while True:
            kids = children[node]
            long = [c for c in kids if weight(c) >= 2]
            if len(long) >= 2:
                palm += trunk
                stack[:0] = long  # the chains below the fork, in URDF order
                break
            if not kids:
                roots.append(root)
                break
            node = max(kids, key=lambda c: (weight(c), -kids.index(c)))
            trunk.append(node)
    return roots, palm


def guess_hand(urdf: str | Path, name: str, *, left: bool = False, surface_points: int = 1024,
               fitted: dict[str, dict] | None = None) -> HandGuess:
    """Guess a description of the hand in ``urdf`` (see the module docstring)."""
    from .kinematics import LevelKinematics

    urdf = Path(urdf).resolve()
    facts = parse_urdf(urdf)
    children, joint_of, moving_below = _tree(facts)
    reasons: list[str] = []

    palm, above, branches, flaps = find_palm(facts, urdf.name)
    reasons.append(
        f"palm: {palm!r}, the first link below the root with several moving branches ({len(branches) + len(flaps)})"
        + (f"; above it {above} carry no part" if above else "")
    )
    if flaps:
        reasons.append(f"palm parts: {flaps} move by one joint only and end there (palm flaps, not fingers)")
    branches, forked = split_forks(facts, branches)
    if forked:
        reasons.append(f"palm parts: {forked} carry several fingers each (a palm flap down to where they fork)")

    # full joint values at the open pose: every joint 0 clamped into its limits
    moving = [j for j in facts.joints if j.type != "fixed"]
    q0 = {j.name: min(max(0.0, j.lower), j.upper) if j.type != "continuous" else 0.0 for j in moving}
    kin = LevelKinematics(facts, [j.name for j in moving], list(facts.links), dtype=torch.float64)
    T = kin(torch.tensor([[q0[j.name] for j in moving]], dtype=torch.float64))[0].numpy()
    index = {l: i for i, l in enumerate(facts.links)}

    def joint_frame(link):
        j = joint_of[link]
        return T[index[j.parent]] @ np.asarray(j.origin)

    has_geometry = {p.link for p in facts.primitives} | {m.link for m in facts.meshes}
    fingers = []
    for b in branches:
        chain = [b]
        while children[chain[-1]]:
            kids = children[chain[-1]]
            chain.append(max(kids, key=lambda c: (moving_below[c] + (joint_of[c].type != "fixed"), -kids.index(c))))
        # the last joint that moves geometry (not a bare sensor frame) flexes the finger
        moves = [l for l in chain if joint_of[l].type != "fixed"]
        shaped = [l for l in moves if has_geometry & set(chain[chain.index(l):])]
        last_moving = (shaped or moves)[-1]
        axis = joint_frame(last_moving)[:3, :3] @ np.asarray(joint_of[last_moving].axis)
        segments = _segments(chain, joint_of, has_geometry)
        flexes = []
        for seg in segments:
            axes = [joint_frame(l)[:3, :3] @ np.asarray(joint_of[l].axis) for l in seg if joint_of[l].type != "fixed"]
            flexes.append(any(abs(float(a @ axis)) > FLEX_COS for a in axes))
        lead = next((i for i, flex in enumerate(flexes) if flex), 0)
        fingers.append(FingerGuess("", chain, segments, {}, joint_frame(b)[:3, 3], axis, flexes, last_moving,
                                   flex_base=joint_frame(segments[lead][0])[:3, 3]))

    # thumb: the finger whose last joint axis is least parallel to the others'; when the
    # axes do not tell (all parallel, as on a gripper whose fingers close on one plane), the
    # finger whose base lies furthest from the other bases (it opposes them)
    thumb = 0
    if len(fingers) >= 3:
        scores = np.round([np.mean([abs(float(f.axis @ g.axis)) for g in fingers if g is not f]) for f in fingers], 3)
        if float(np.ptp(scores)) >= AXIS_TIE:
            thumb = int(np.argmin(scores))
            reasons.append(
                f"thumb: the chain from {fingers[thumb].chain[0]!r}, whose last joint axis is least parallel to the "
                f"others' (mean |cos| {scores[thumb]:.2f}; others "
                + ", ".join(f"{s:.2f}" for i, s in enumerate(scores) if i != thumb) + ")"
            )
        else:
            # the finger that points against the others (a fixed finger facing two across the
            # palm), else the one whose base lies furthest from the others' bases
            def pointing(f):
                d = T[index[f.chain[-1]]][:3, 3] - f.base
                return d / max(np.linalg.norm(d), 1e-9)

            facing = np.round([np.mean([float(pointing(f) @ pointing(g)) for g in fingers if g is not f])
                               for f in fingers], 3)
            apart = np.round([np.linalg.norm(f.base - np.mean([g.base for g in fingers if g is not f], axis=0))
                              for f in fingers], 3)
            if float(np.ptp(facing)) >= AXIS_TIE and int(np.sum(facing <= facing.min() + 1e-3)) == 1:
                thumb = int(np.argmin(facing))
                reasons.append(
                    f"thumb: the chain from {fingers[thumb].chain[0]!r}, which points against the other fingers "
                    f"(mean cos {facing[thumb]:.2f} with their directions; others "
                    + ", ".join(f"{x:.2f}" for i, x in enumerate(facing) if i != thumb)
                    + f"; the flexion axes do not tell, mean |cos| {scores.min():.2f} to {scores.max():.2f})"
                )
            elif float(np.ptp(apart)) < 1e-3:
                thumb = int(np.argmax(apart))
                reasons.append(f"thumb: the chain from {fingers[thumb].chain[0]!r}, the first in URDF order (the fingers "
                               "are alike: parallel flexion axes, bases evenly spread)")
            else:
                thumb = int(np.argmax(apart))
                reasons.append(
                    f"thumb: the chain from {fingers[thumb].chain[0]!r}, whose base lies furthest from the other fingers' "
                    f"bases ({apart[thumb] * 1000:.0f} mm; the flexion axes do not tell, mean |cos| {scores.min():.2f} "
                    f"to {scores.max():.2f})"
                )
    else:
        reasons.append(f"thumb: the chain from {fingers[0].chain[0]!r} (two fingers: the first is called the thumb)")
    others = [f for i, f in enumerate(fingers) if i != thumb]
    if len(others) > len(FINGER_ORDER):
        raise DescriptionError(f"{urdf.name}: {len(others) + 1} fingers found; cmt's parts name at most 5; map the links by hand")
    # across the palm: the bases of the fingers' proximal segments (past any metacarpal),
    # along their principal direction square to the fingers
    def seg_base(f):
        lead = next((i for i, flex in enumerate(f.flexes) if flex), 0)
        seg = f.segments[max(len(f.segments) - 3, lead)]
        return joint_frame(seg[0])[:3, 3]

    bases = np.stack([seg_base(f) for f in others])
    along = np.mean([T[index[f.chain[-1]]][:3, 3] - b for f, b in zip(others, bases)], axis=0)
    along = along / max(np.linalg.norm(along), 1e-9)
    thumb_at = np.mean([joint_frame(l)[:3, 3] for l in fingers[thumb].chain], axis=0)
    order = list(range(len(others)))
    if len(others) >= 2:
        centred = bases - bases.mean(0)
        centred = centred - np.outer(centred @ along, along)
        u = np.linalg.svd(centred, full_matrices=False)[2][0]
        side = float(u @ (thumb_at - bases.mean(0)))
        if side < 0:
            u = -u
        proj = np.round(centred @ u, 4)
        order = sorted(order, key=lambda i: -proj[i]) if abs(side) > 1e-4 else order
        why = "across the palm from the thumb side" if abs(side) > 1e-4 else "in URDF order (the thumb sits midway)"
    else:
        why = "the one other finger"
    fingers[thumb].name = "thumb"
    for rank, i in enumerate(order):
        others[i].name = FINGER_ORDER[rank]
    reasons.append("fingers " + why + ": " + ", ".join(f"{others[i].name} = {others[i].chain[0]!r}" for i in order))

    link_parts: dict[str, str] = {palm: "palm", **{l: "palm" for l in forked}}
    for flap in flaps:
        stack = [flap]
        while stack:
            link = stack.pop()
            link_parts[link] = "palm"
            stack += children[link]
    for f in fingers:
        f.parts = _segment_parts(f.segments, f.name, f.flexes)
        link_parts.update(f.parts)
        segs = " | ".join("+".join(s) for s in f.segments)
        reasons.append(f"{f.name}: segments {segs} -> " + ", ".join(dict.fromkeys(f.parts[s[0]] for s in f.segments)))
    # links on a finger branch but off its chain take the part of their chain ancestor
    for f in fingers:
        stack = list(f.chain)
        while stack:
            link = stack.pop()
            for c in children[link]:
                if c not in link_parts:
                    link_parts[c] = link_parts[link]
                    stack.append(c)
    actuated = {j.name for j in moving} - {m.joint for m in facts.mimic}
    open_pose = {j.name: q0[j.name] for j in moving if j.name in actuated}

    guess = HandGuess(name, urdf, palm, fingers, {l: link_parts[l] for l in facts.links if l in link_parts},
                      open_pose, reasons=reasons, fitted=dict(fitted or {}), surface_points=surface_points)
    _palm_and_tips(guess, facts, left)
    return guess


def _palm_and_tips(guess: HandGuess, facts: UrdfFacts, left: bool) -> None:
    """Fill the palm frame and fingertip keypoints from the hand's geometry at the open pose."""
    from .urdf_hand import URDFHand

    provisional = HandDescription(
        path=guess.urdf.with_suffix(".toml"), name=guess.name, urdf=guess.urdf,
        link_parts={l: PART_IDS[p] for l, p in guess.link_parts.items()},
        keypoints=(Keypoint("palm", guess.palm_link, (0.0, 0.0, 0.0)),),
        palm=PalmFrame((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
        open_pose=dict(guess.open_pose), surface_points=512,
    )
    hand = URDFHand(provisional, dtype=torch.float64)
    state = hand.forward(hand.make_pose(batch_size=1))
    T = state.link_transforms[0].numpy()
    idx = {l: i for i, l in enumerate(hand.link_names)}
    limits = {j.name: (j.lower, j.upper) for j in facts.joints}
    joint_of = {j.child: j for j in facts.joints}
    rng = np.random.default_rng(0)

    def world(link, local):
        M = T[idx[link]]
        return local @ M[:3, :3].T + M[:3, 3]

    tips, flex, pivots = {}, {}, {}
    for f in guess.fingers:
        distal = f.segments[-1]
        samples = []
        for p in hand.primitives:
            if p.link in distal:
                local, _ = sample_primitive_surface(p, 400, rng)
                samples += [(p.link, x, w) for x, w in zip(local, world(p.link, local))]
        if not samples:
            raise DescriptionError(
                f"{guess.urdf.name}: the distal segment {distal} of the {f.name} has no collision geometry; "
                "give it primitives or a mesh collision"
            )
        pts = np.stack([s[2] for s in samples])
        inside = hand.signed_distance(state, torch.as_tensor(pts)[None])[0].numpy() < -1e-4
        base = T[idx[distal[0]]][:3, 3]
        d = pts.mean(0) - base
        d = d / max(np.linalg.norm(d), 1e-9)
        # the direction the tip moves when the last joint flexes (the larger side of its range)
        j = joint_of[f.flex_link]
        lo, hi = limits[j.name]
        q = guess.open_pose.get(j.name, 0.0)
        sign = 1.0 if hi - q >= q - lo else -1.0
        pivot = (T[idx[j.parent]] @ np.asarray(j.origin))[:3, 3]
        v = sign * np.cross(f.axis, pts.mean(0) - pivot)
        v = v / max(np.linalg.norm(v), 1e-9)
        proj = pts @ d
        ok = (proj >= proj[~inside].max() - TIP_SETBACK) & ~inside if (~inside).any() else proj >= proj.max() - TIP_SETBACK
        best = int(np.argmax(np.where(ok, pts @ v, -np.inf)))
        f.tip_link, f.tip_xyz = samples[best][0], tuple(float(x) for x in samples[best][1])
        tips[f.name], flex[f.name] = pts[best], v
        pivots[f.name] = (T[idx[joint_of[distal[0]].parent]] @ np.asarray(joint_of[distal[0]].origin))[:3, 3]
        guess.keypoints.append(Keypoint(f"{f.name}_tip", f.tip_link, f.tip_xyz, fingertip=True))

    others = [f for f in guess.fingers if f.name != "thumb"]
    thumb = next(f for f in guess.fingers if f.name == "thumb")
    # finger: along the fingers' joints, first flexing joint (past a swivel or a metacarpal) to
    # the joint of the distal segment (the pad points lie off that line, by the phalanx's
    # radius); the tips where a finger has one joint
    axes = []
    for f in others or guess.fingers:
        base = f.base if f.flex_base is None else f.flex_base
        far = pivots[f.name] - base
        if np.linalg.norm(far) <= 0.005:
            far = tips[f.name] - base
        axes.append(far / max(np.linalg.norm(far), 1e-9))
    finger = np.mean(axes, axis=0)
    finger /= np.linalg.norm(finger)
    # fingers that close towards each other from all sides (a radial gripper), or a thumb that
    # closes against the others from across the palm (a Barrett-like hand), grip above the
    # palm: the palm then faces where the fingers point
    spread = float(np.linalg.norm(np.mean([flex[f.name] for f in guess.fingers], axis=0)))
    opposed = bool(others) and float(flex["thumb"] @ np.mean([flex[f.name] for f in others], axis=0)) < -OPPOSED_COS
    radial = spread < 0.3 or opposed
    if radial:
        normal = finger
        towards_thumb = thumb.base - np.mean([f.base for f in guess.fingers], axis=0)
        finger = towards_thumb - normal * (towards_thumb @ normal)
        finger = finger / max(np.linalg.norm(finger), 1e-9)
    else:
        normal = np.mean([flex[f.name] for f in others], axis=0)
        normal -= finger * (normal @ finger)
        if np.linalg.norm(normal) < 1e-6:
            normal = flex["thumb"] - finger * (flex["thumb"] @ finger)
        normal /= np.linalg.norm(normal)
    # centre: the palm surface point facing the normal nearest the palm's centroid (across the palm)
    on_palm = (hand.surface_links == idx[guess.palm_link]).numpy()
    pts = state.surface_points[0].numpy()[on_palm]
    nrm = state.surface_normals[0].numpy()[on_palm]
    c0 = pts.mean(0)
    facing = nrm @ normal > 0.5
    if facing.any():
        off = pts[facing] - c0
        lateral = np.linalg.norm(off - np.outer(off @ normal, normal), axis=1)
        centre = pts[facing][int(np.argmin(lateral))]
    else:
        centre = c0
    guess.palm = PalmFrame(tuple(centre.tolist()), tuple(normal.tolist()), tuple(finger.tolist()))
    Pm = T[idx[guess.palm_link]]
    guess.keypoints.append(Keypoint("palm_centre", guess.palm_link, tuple(((centre - Pm[:3, 3]) @ Pm[:3, :3]).tolist())))
    if radial:
        guess.reasons.append(
            "palm frame: the fingers close " + ("against the thumb from across the palm" if opposed and spread >= 0.3
                                                else "from all sides (radial gripper)")
            + ", so normal = the fingers' direction "
            + _fmt(normal) + "; finger = towards the thumb's base " + _fmt(finger) + "; centre = palm surface facing it "
            + _fmt(centre)
        )
    else:
        guess.reasons.append(
            "palm frame: finger = mean direction from each finger's first flexing joint to its distal joint " + _fmt(finger) + "; normal = where the fingertips move "
            "when the fingers flex " + _fmt(normal) + "; centre = palm surface facing it " + _fmt(centre)
        )
    guess.reasons.append("fingertips: on each distal segment, the pad point within 5 mm of its far end: "
                         + ", ".join(f"{f.name} on {f.tip_link!r}" for f in guess.fingers))
    if radial or not others:
        return
    # handedness: for a right hand the thumb lies on the side of finger x normal
    side = float(np.cross(finger, normal) @ (thumb.base - np.mean([f.base for f in others], axis=0)))
    if abs(side) < HANDED_GAP:
        guess.reasons.append("handedness: none, the thumb lies midway between the other fingers (a symmetric hand)")
        return
    looks = "right" if side > 0 else "left"
    said = "left" if left else "right"
    note = "" if looks == said else f" (but it was said to be a {said} hand: check the thumb and the palm normal)"
    guess.reasons.append(f"handedness: the thumb lies on the {'finger x normal' if side > 0 else 'normal x finger'} side, "
                         f"as on a {looks} hand{note}")


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in v) + "]"
