"""Generators of hand tools: hammer, screwdriver, knife, pen, power drill, flashlight.

Long tools lie along +x with the working end (tip, blade, light) at +x; the hammer stands
with its handle along +z, head on top and striking face towards +x; the power drill points
its chuck at +x with the handle hanging towards −z. Lengths in metres.
"""

from __future__ import annotations

import numpy as np

from .geometry import (
    XZ_PLANE,
    Profile,
    bezier,
    blob,
    box,
    cylinder,
    extrude,
    hull,
    lathe,
    smooth_curve,
    sweep,
)
from .spec import Assembly, Sampler

PI = np.pi


def hammer(s: Sampler) -> Assembly:
    """Hammer: oval handle with a grip and flared end, head of claw / ball-peen / club type.

    Canonical: handle along +z (grip at the bottom), head on top, striking face +x.
    """
    L = s.uniform("length", 0.25, 0.33)
    r_grip = s.uniform("grip_radius", 0.0145, 0.0185)
    r_neck = s.uniform("neck_radius", 0.0095, 0.0125)
    grip_len = L * s.uniform("grip_fraction", 0.35, 0.5)
    r_end = r_grip * s.uniform("end_flare", 1.04, 1.18)
    oval = s.uniform("handle_oval", 0.65, 0.85)
    kind = s.choice("head", ["claw", "ball_peen", "club"], weights=[0.5, 0.3, 0.2])
    rf = s.uniform("face_radius", 0.012, 0.016)
    lf = s.uniform("face_length", 0.035, 0.05)
    ex = s.uniform("eye_half_length", 0.014, 0.019)
    ey = rf * s.uniform("eye_width_ratio", 0.8, 1.0)
    hh = s.uniform("head_half_height", 0.014, 0.02)
    zc = L - hh
    p = Profile(0.0, 0.0).to(r_end * 0.85, 0.0, "grip").to(r_end, 0.005, "grip")
    p.to(r_end * 0.98, 0.012, "grip").to(r_grip, 0.03, "grip")
    for h in np.linspace(0.03, grip_len, 6)[1:]:
        p.to(r_grip * (1 + 0.03 * np.sin(PI * (h - 0.03) / (grip_len - 0.03))), h, "grip")
    hs, rs = smooth_curve([grip_len, grip_len + 0.035, zc - hh - 0.01, zc - hh, zc],
                          [r_grip * 0.96, r_neck * 1.08, r_neck, r_neck * 1.1, r_neck * 1.1], 14)
    for h, r in zip(hs[1:], rs[1:]):
        p.to(r, h, "handle")
    p.to(0.0, zc, "handle")
    parts = [lathe(p, sections=36, scale=(1.0, oval))]
    parts.append(blob((ex, ey, hh), label="head", exponents=(0.35, 0.35), center=(0, 0, zc)))

    def face(sign: float):
        q = Profile(0.0, 0.0).to(rf * 0.82, 0.0, "head").to(rf * 0.85, 0.3 * lf, "head")
        q.to(rf, 0.5 * lf, "head").to(rf, lf - 0.003, "head").to(rf * 0.88, lf, "head").to(0.0, lf, "head")
        part = lathe(q, sections=36, axis="x")
        if sign < 0:
            part = part.transform(np.diag([-1.0, 1.0, 1.0]))
        return part.translate((0, 0, zc))

    parts.append(face(+1))
    cutters = []
    if kind == "claw":
        lc = s.uniform("claw_length", 0.06, 0.085)
        drop = s.uniform("claw_drop", 0.015, 0.035)
        path = bezier([(-0.3 * ex, 0, zc), (-0.5 * lc, 0, zc + 0.002), (-0.85 * lc, 0, zc - 0.4 * drop),
                       (-lc, 0, zc - drop)], 24)
        u = np.linspace(0, 1, len(path))
        parts.append(sweep(path, hh * (0.85 - 0.7 * u), ey * (0.95 - 0.15 * u), label="head",
                           sides=20, exponent=3.5, binormal=(0, 1, 0)))
        slot = s.uniform("claw_slot", 0.003, 0.005)
        slot_len = 0.55 * lc + 0.01  # from the tip back to 45 % of the claw
        cutters.append(box((slot_len, slot, 0.1), label="head",
                           center=(-(0.45 * lc + slot_len / 2), 0, zc)))
    elif kind == "ball_peen":
        lp = s.uniform("peen_length", 0.03, 0.045)
        rb = rf * s.uniform("ball_ratio", 0.75, 0.95)
        rn2 = rf * 0.6
        c = lp - rb  # ball centre along the (mirrored) axis
        h_join = c - np.sqrt(rb**2 - rn2**2)
        a0 = np.arctan2(h_join - c, rn2)
        q = Profile(0.0, 0.0).to(rf * 0.82, 0.0, "head").to(rn2, h_join, "head")
        for ang in np.linspace(a0, PI / 2, 12)[1:]:
            q.to(max(rb * np.cos(ang), 0.0), c + rb * np.sin(ang), "head")
        part = lathe(q, sections=36, axis="x").transform(np.diag([-1.0, 1.0, 1.0]))
        parts.append(part.translate((0, 0, zc)))
    else:
        parts.append(face(-1))
    return Assembly(parts, cutters)


def screwdriver(s: Sampler) -> Assembly:
    """Screwdriver: smooth or fluted handle, round shaft, flat or Phillips tip (+x)."""
    Lh = s.uniform("handle_length", 0.075, 0.12)
    rh = s.uniform("handle_radius", 0.011, 0.019)
    flutes = int(s.choice("flutes", ["0", "6", "8"], weights=[0.35, 0.4, 0.25]))
    depth = s.uniform("flute_depth", 0.04, 0.09) if flutes else 0.0
    rsh = s.uniform("shaft_radius", 0.0022, 0.004)
    Ls = s.uniform("shaft_length", 0.05, 0.17)
    tip_kind = s.choice("tip", ["flat", "phillips"])
    tl = s.uniform("tip_length", 0.006, 0.011)
    hs, rs = smooth_curve([0.0, 0.018, 0.35 * Lh, 0.75 * Lh, 0.92 * Lh, Lh],
                          [rh * 0.8, rh, rh * s.uniform("handle_bulge", 1.0, 1.08), rh * 0.92,
                           rh * 0.62, rh * 0.45], 22)
    p = Profile(0.0, -0.002).to(rh * 0.55, -0.002, "handle")
    for h, r in zip(hs, rs):
        p.to(r, h, "handle")
    p.to(max(rsh * 1.6, rh * 0.3), Lh + 0.006, "handle").to(0.0, Lh + 0.006, "handle")

    def flute(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        if not flutes:
            return np.ones_like(theta)
        w = np.clip(np.minimum((h - 0.012) / 0.01, (0.85 * Lh - h) / 0.01), 0.0, 1.0)
        return 1.0 - depth * w * (0.5 + 0.5 * np.cos(flutes * theta))

    parts = [lathe(p, sections=48, axis="x", modulate=flute)]
    x1 = Lh + Ls
    parts.append(cylinder(rsh, (Lh - 0.01, 0, 0), (x1, 0, 0), label="shaft", sections=20))
    if tip_kind == "flat":
        w = rsh * s.uniform("blade_width", 1.0, 1.35)
        th = s.uniform("blade_thickness", 0.0005, 0.0008)
        ang = np.linspace(0, 2 * PI, 20, endpoint=False)
        ring = np.stack([np.full(20, x1 - 0.001), rsh * np.cos(ang), rsh * np.sin(ang)], 1)
        end = np.array([[x1 + tl, sy * w, sz * th / 2] for sy in (-1, 1) for sz in (-1, 1)])
        parts.append(hull(np.concatenate([ring, end]), label="tip"))
    else:
        q = Profile(0.0, -0.001).to(rsh, -0.001, "tip").to(rsh, 0.3 * tl, "tip")
        q.to(rsh * 0.35, tl, "tip").to(0.0, tl + 0.0005, "tip")

        def cross(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
            w = np.clip((h - 0.3 * tl) / (0.3 * tl), 0.0, 1.0)
            return 1.0 - 0.45 * w * (1 - np.abs(np.cos(2 * theta)) ** 0.5)

        parts.append(lathe(q, sections=32, axis="x", modulate=cross).translate((x1, 0, 0)))
    return Assembly(parts)


def knife(s: Sampler) -> Assembly:
    """Kitchen knife: chef / utility / paring / bread blade (flat, edge −z, tip +x), rounded
    handle, optional bolster."""
    kind = s.choice("kind", ["chef", "utility", "paring", "bread"], weights=[0.35, 0.25, 0.2, 0.2])
    ranges = {"chef": ((0.15, 0.21), (0.035, 0.05), (0.11, 0.13)),
              "utility": ((0.11, 0.15), (0.022, 0.03), (0.1, 0.12)),
              "paring": ((0.07, 0.1), (0.016, 0.022), (0.085, 0.1)),
              "bread": ((0.18, 0.23), (0.025, 0.032), (0.11, 0.13))}[kind]
    Lb = s.uniform("blade_length", *ranges[0])
    hb = s.uniform("blade_height", *ranges[1])
    Lh = s.uniform("handle_length", *ranges[2])
    tb = s.uniform("blade_thickness", 0.0015, 0.0025)
    hh = s.uniform("handle_height", 0.018, 0.026)
    ht = s.uniform("handle_thickness", 0.013, 0.019)
    tip_z = hb / 2 - hb * s.uniform("tip_drop", 0.15, 0.5)
    x_d = Lb * s.uniform("spine_straight", 0.55, 0.85)
    x_b = Lb * s.uniform("belly_start", 0.25, 0.6)
    k = s.uniform("belly_shape", 1.6, 2.6)
    xs = np.linspace(0.0, Lb, 40)
    edge = np.where(xs < x_b, -hb / 2, -hb / 2 + (tip_z + hb / 2) * (np.clip(xs - x_b, 0, None) / (Lb - x_b)) ** k)
    xs_e = xs
    if kind == "bread":  # scalloped (serrated) edge
        xs_e = np.linspace(0.0, Lb, 160)
        edge = np.interp(xs_e, xs, edge) + 0.0012 * np.abs(np.sin(PI * xs_e / 0.006)) * (xs_e < Lb - 0.01)
    spine = np.where(xs < x_d, hb / 2, hb / 2 - (hb / 2 - tip_z) * (np.clip(xs - x_d, 0, None) / (Lb - x_d)) ** 2)
    tang_h = 0.3 * min(hb, hh)
    tang = 0.02
    lower = [(-tang, -tang_h), (0.0, -tang_h)] + list(zip(xs_e[:-1], edge[:-1]))
    upper = [(Lb, tip_z)] + list(zip(xs[::-1][1:], spine[::-1][1:])) + [(0.0, tang_h), (-tang, tang_h)]
    outline = np.array(lower + upper)
    blade = extrude([outline], tb, label="blade").translate((0, 0, -tb / 2)).transform(XZ_PLANE)
    zh = max(0.0, hb / 2 - hh / 2) * s.uniform("handle_drop", 0.6, 1.0)
    prof_h, prof_r = smooth_curve([0.0, 0.004, 0.015, 0.5 * Lh, Lh - 0.01, Lh],
                                  [0.6, 0.85, 1.0, s.uniform("handle_belly", 1.0, 1.08), 0.95, 0.9], 20)
    p = Profile(0.0, 0.0)
    for h, r in zip(prof_h, prof_r):
        p.to(r, h, "handle")
    p.to(0.0, Lh, "handle")
    sq = s.uniform("handle_squareness", 2.0, 3.5)

    def squarish(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        return (np.abs(np.cos(theta)) ** sq + np.abs(np.sin(theta)) ** sq) ** (-1 / sq)

    handle = lathe(p, sections=40, axis="x", scale=(ht / 2, hh / 2), modulate=squarish)
    parts = [blade, handle.translate((-Lh + 0.002, 0, zh))]
    if s.flag("bolster", 0.7 if kind == "chef" else 0.35):
        bl = s.uniform("bolster_length", 0.008, 0.015)
        parts.append(blob((bl / 2, ht * 0.42, hh * 0.48), label="bolster", exponents=(0.5, 0.5),
                          center=(0.0, 0.0, zh)))
    return Assembly(parts)


def pen(s: Sampler) -> Assembly:
    """Ballpoint pen: barrel (round or hexagonal), rubber grip, conical tip (+x), optional
    click button at the rear and pocket clip on +z."""
    L = s.uniform("length", 0.13, 0.15)
    r = s.uniform("radius", 0.0042, 0.0062)
    cone = s.uniform("cone_length", 0.01, 0.018)
    grip_len = s.uniform("grip_length", 0.025, 0.04)
    grip_dr = s.uniform("grip_offset", -0.0003, 0.0009)
    hexagonal = s.flag("hexagonal", 0.25)
    has_button = s.flag("button", 0.6)
    has_clip = s.flag("clip", 0.75)
    b_len = s.uniform("button_length", 0.005, 0.009) if has_button else 0.0
    x_grip = L - cone - grip_len
    p = Profile(0.0, b_len).to(r * 0.85, b_len, "body").to(r, b_len + 0.0015, "body")
    for x in np.linspace(b_len + 0.0015, x_grip - 0.002, 6)[1:]:
        p.to(r, x, "body")
    rg = r + grip_dr
    p.to(rg, x_grip, "grip")
    for x in np.linspace(x_grip, L - cone, 6)[1:]:
        u = (x - x_grip) / grip_len
        p.to(rg - 0.0004 * np.sin(PI * u), x, "grip")
    p.to(min(r, rg) * 0.92, L - cone + 0.001, "tip")
    p.to(0.0013, L - 0.0012, "tip").to(0.0006, L - 0.0004, "tip").to(0.0, L, "tip")

    def hexagon(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        if not hexagonal:
            return np.ones_like(theta)
        f = np.cos(PI / 6) / np.cos(np.mod(theta, PI / 3) - PI / 6)
        w = (h > b_len + 0.001) & (h < x_grip - 0.001)
        return np.where(w, f, 1.0)

    parts = [lathe(p, sections=48, axis="x", modulate=hexagon)]
    if has_button:
        rb = r * s.uniform("button_radius", 0.45, 0.65)
        q = Profile(0.0, 0.0).to(rb * 0.8, 0.0, "button").to(rb, 0.001, "button")
        q.to(rb, b_len + 0.002, "button").to(0.0, b_len + 0.002, "button")
        parts.append(lathe(q, sections=24, axis="x"))
    if has_clip:
        cl = s.uniform("clip_length", 0.035, 0.05)
        cw = s.uniform("clip_width", 0.0025, 0.0035)
        x0 = b_len + 0.003
        path = np.array([(x0, 0, r - 0.0012), (x0 + 0.002, 0, r + 0.0008), (x0 + 0.005, 0, r + 0.0016),
                         (x0 + cl * 0.5, 0, r + 0.0013), (x0 + cl, 0, r + 0.0009)])
        path = bezier(path, 16)
        parts.append(sweep(path, 0.00055, cw / 2, label="clip", sides=12, exponent=4.0,
                           binormal=(0, 1, 0), round_ends=(False, True)))
    return Assembly(parts)


def power_drill(s: Sampler) -> Assembly:
    """Cordless drill: motor housing along x, chuck (and optional bit) at +x, pistol handle
    towards −z with the trigger at its top front, battery pack at the bottom."""
    Lb = s.uniform("body_length", 0.13, 0.19)
    Rb = s.uniform("body_radius", 0.026, 0.036)
    Rf = Rb * s.uniform("front_ratio", 0.65, 0.85)
    oval = s.uniform("body_oval", 0.78, 0.95)
    rc, Lc = s.uniform("chuck_radius", 0.012, 0.019), s.uniform("chuck_length", 0.03, 0.05)
    has_bit = s.flag("bit", 0.5)
    Lh = s.uniform("handle_length", 0.1, 0.13)
    tilt = np.radians(s.uniform("handle_tilt_deg", -5.0, 20.0))
    ax, by = s.uniform("handle_depth", 0.016, 0.021), s.uniform("handle_width", 0.013, 0.017)
    xh = Lb * s.uniform("handle_position", 0.3, 0.5)
    hs, rs = smooth_curve([0.0, 0.012, 0.04, 0.35 * Lb, 0.8 * Lb, Lb],
                          [0.55 * Rb, 0.9 * Rb, Rb, Rb, Rf, 0.85 * Rf], 24)
    p = Profile(0.0, 0.0)
    for h, r in zip(hs, rs):
        p.to(r, h, "body")
    p.to(0.0, Lb, "body")
    parts = [lathe(p, sections=40, axis="x", scale=(oval, 1.0))]
    c = Profile(0.0, Lb - 0.004).to(rc * 1.05, Lb - 0.004, "chuck").to(rc * 1.05, Lb + 0.5 * Lc, "chuck")
    c.to(rc * 0.75, Lb + Lc, "chuck").to(0.0, Lb + Lc, "chuck")
    knurl = s.uniform("chuck_knurl", 0.0, 0.06)
    parts.append(lathe(c, sections=48, axis="x",
                       modulate=lambda th, h: 1 + knurl * np.cos(16 * th) * (h < Lb + 0.45 * Lc)))
    if has_bit:
        rbit, lbit = s.uniform("bit_radius", 0.002, 0.004), s.uniform("bit_length", 0.03, 0.07)
        x0 = Lb + Lc - 0.003
        q = Profile(0.0, x0).to(rbit, x0, "bit").to(rbit, x0 + lbit - 2 * rbit, "bit").to(0.0, x0 + lbit, "bit")
        parts.append(lathe(q, sections=16, axis="x"))
    bottom = np.array([xh - Lh * np.sin(tilt), 0.0, -Lh])
    path = bezier([(xh, 0, 0), (xh + 0.1 * Lh * np.sin(tilt) + 0.004, 0, -0.5 * Lh), bottom], 20)
    u = np.linspace(0, 1, len(path))
    parts.append(sweep(path, ax * (1 - 0.08 * np.sin(PI * u)), by, label="handle", sides=20,
                       exponent=2.5, binormal=(0, 1, 0)))
    bx, bw, bz = (s.uniform("battery_length", 0.07, 0.11) / 2, s.uniform("battery_width", 0.055, 0.08) / 2,
                  s.uniform("battery_height", 0.022, 0.04) / 2)
    bcx = max(bottom[0] + s.uniform("battery_shift", -0.01, 0.02), bx - 0.01)
    parts.append(blob((bx, bw, bz), label="battery", exponents=(0.3, 0.35),
                      center=(bcx, 0, -Lh - 0.8 * bz), subdivisions=4))
    tz = s.uniform("trigger_height", 0.011, 0.015)
    r_at = float(np.interp(xh, hs, rs))
    zt = -r_at - 0.9 * tz
    x_center = float(np.interp(-zt, -path[:, 2], path[:, 0]))
    parts.append(blob((0.008, 0.006, tz), label="trigger", exponents=(0.6, 0.6),
                      center=(x_center + ax * 0.97 + 0.003, 0, zt)))
    return Assembly(parts)


def flashlight(s: Sampler) -> Assembly:
    """Flashlight: penlight / tactical / large; tail cap, (knurled) body, flared head with
    recessed lens (+x), side or tail switch."""
    kind = s.choice("kind", ["penlight", "tactical", "large"], weights=[0.25, 0.45, 0.3])
    L = s.uniform("length", *{"penlight": (0.1, 0.14), "tactical": (0.11, 0.17), "large": (0.18, 0.26)}[kind])
    rb = s.uniform("body_radius", *{"penlight": (0.0065, 0.009), "tactical": (0.011, 0.015),
                                    "large": (0.015, 0.02)}[kind])
    rh = rb * s.uniform("head_ratio", *{"penlight": (1.0, 1.12), "tactical": (1.3, 1.7),
                                        "large": (1.4, 1.7)}[kind])
    Lh = L * s.uniform("head_fraction", 0.18, 0.28)
    Lt = s.uniform("tail_length", 0.012, 0.025)
    rt = rb * s.uniform("tail_ratio", 1.0, 1.1)
    knurl = s.uniform("knurl", 0.015, 0.03) if s.flag("knurled", 0.6) else 0.0
    side_switch = s.flag("side_switch", 0.5)
    recess = s.uniform("lens_recess", 0.002, 0.006)
    lip = min(0.0025, 0.3 * rh)
    p = Profile(0.0, 0.0).to(rt * 0.8, 0.0, "tail").to(rt, 0.003, "tail").to(rt, Lt, "tail")
    p.to(rb * 0.96, Lt + 0.001, "body")
    for x in np.linspace(Lt + 0.002, L - Lh, 8):
        p.to(rb, x, "body")
    flare = min(0.6 * Lh, max(0.004, 1.5 * (rh - rb)))
    for u in np.linspace(0.0, 1.0, 6)[1:]:
        p.to(rb + (rh - rb) * (3 * u**2 - 2 * u**3), L - Lh + u * flare, "head")
    p.to(rh, L - 0.0015, "head").to(rh - 0.0008, L, "head").to(rh - lip, L, "head")
    p.to(rh - lip, L - recess, "head").to(0.0, L - recess, "lens")

    def grip(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        w = (h > Lt + 0.006) & (h < L - Lh - 0.01)
        return 1.0 + knurl * np.cos(24 * theta) * w

    parts = [lathe(p, sections=48, axis="x", modulate=grip)]
    if side_switch:
        sr = s.uniform("switch_radius", 0.003, 0.005)
        xs = L - Lh - s.uniform("switch_offset", 0.006, 0.015)
        parts.append(cylinder(sr, (xs, 0, rb * 0.7), (xs, 0, rb * (1 + knurl) + 0.0015), label="button",
                              sections=20))
    else:
        sr = min(rt * 0.6, s.uniform("switch_radius", 0.004, 0.008))
        q = Profile(0.0, -0.003).to(sr * 0.8, -0.003, "button").to(sr, -0.0015, "button").to(sr, 0.002, "button")
        q.to(0.0, 0.002, "button")
        parts.append(lathe(q, sections=32, axis="x"))
    return Assembly(parts)
