"""Generators of devices: binoculars, camera, eyeglasses, light bulb, mouse, phone, game
controller, headphones. Lengths in metres; canonical frames in each docstring.
"""

from __future__ import annotations

import numpy as np

from .geometry import (
    XZ_PLANE,
    Part,
    Profile,
    bezier,
    blob,
    box,
    cylinder,
    extrude,
    hull,
    lathe,
    rounded_box,
    rounded_rect,
    smooth_curve,
    superellipse_outline,
    sweep,
)
from .spec import Assembly, Sampler

PI = np.pi


def _mirror_x(part: Part) -> Part:
    return part.transform(np.diag([-1.0, 1.0, 1.0]))


def binoculars(s: Sampler) -> Assembly:
    """Roof-prism binoculars: optical axes along +x (objectives at +x, eyepieces at −x),
    barrels side by side along y, hinge (bridge) between them, focus wheel on top."""
    Lb = s.uniform("barrel_length", 0.1, 0.16)
    rb = s.uniform("barrel_radius", 0.017, 0.026)
    ro = rb * s.uniform("objective_flare", 1.0, 1.28)
    Le, re = s.uniform("eyepiece_length", 0.015, 0.025), s.uniform("eyepiece_radius", 0.011, 0.016)
    sep = s.record("axis_separation", max(2 * ro + s.uniform("barrel_gap", 0.003, 0.012),
                                          s.uniform("min_separation", 0.058, 0.07)))
    recess = s.uniform("lens_recess", 0.003, 0.008)
    re = min(re, 0.9 * rb)
    p = Profile(0.0, 0.002).to(re - 0.002, 0.002, "eyepiece").to(re - 0.002, 0.0, "eyepiece")
    p.to(re, 0.0, "eyepiece").to(re, Le, "eyepiece").to(rb * 0.92, Le + 0.004, "body")
    p.to(rb, Le + 0.008, "body")
    for u in np.linspace(0.0, 1.0, 8)[1:]:
        x = Le + 0.008 + u * (0.85 * Lb - Le - 0.008)
        w = np.clip((u - 0.55) / 0.45, 0.0, 1.0)
        p.to(rb + (ro - rb) * (3 * w**2 - 2 * w**3), x, "body")
    p.to(ro, Lb, "body").to(ro - 0.0025, Lb, "body").to(ro - 0.0025, Lb - recess, "body")
    p.to(0.0, Lb - recess, "lens")
    barrel = lathe(p, sections=40, axis="x")
    parts = [barrel.translate((0, sep / 2, 0)), barrel.translate((0, -sep / 2, 0))]
    rh = s.uniform("hinge_radius", 0.007, 0.011)
    xh1 = Lb * s.uniform("hinge_end", 0.55, 0.8)
    parts.append(cylinder(rh, (Le + 0.004, 0, 0), (xh1, 0, 0), label="bridge", sections=24))
    bl = s.uniform("bridge_length", 0.02, 0.035)
    parts.append(box((bl, sep, 1.6 * rh), label="bridge", center=(Le + 0.006 + bl / 2, 0, 0)))
    if s.flag("front_bridge", 0.5):
        parts.append(box((0.7 * bl, sep, 1.4 * rh), label="bridge", center=(xh1 - 0.35 * bl, 0, 0)))
    rw = s.uniform("wheel_radius", 0.0075, 0.011)
    ww = min(s.uniform("wheel_width", 0.012, 0.02), max(0.006, sep - 2 * rb + 0.004))
    xw = Le + 0.006 + bl * s.uniform("wheel_position", 0.3, 0.7)
    w = Profile(0.0, -ww / 2).to(rw * 0.9, -ww / 2, "wheel").to(rw, -ww / 2 + 0.001, "wheel")
    w.to(rw, ww / 2 - 0.001, "wheel").to(rw * 0.9, ww / 2, "wheel").to(0.0, ww / 2, "wheel")
    parts.append(lathe(w, sections=36, axis="y", modulate=lambda th, h: 1 + 0.04 * np.cos(18 * th))
                 .translate((xw, 0, rh + 0.4 * rw)))
    return Assembly(parts)


def camera(s: Sampler) -> Assembly:
    """Compact or DSLR-style camera: lens along +x (the camera looks towards +x), body wide
    along y, top +z; hand grip on the −y side (the user's right), shutter button on top."""
    kind = s.choice("kind", ["compact", "dslr"], weights=[0.45, 0.55])
    if kind == "compact":
        W, Hc, D = s.uniform("width", 0.095, 0.115), s.uniform("height", 0.055, 0.068), s.uniform("depth", 0.022, 0.035)
        rl, ll = s.uniform("lens_radius", 0.012, 0.02), s.uniform("lens_length", 0.006, 0.02)
    else:
        W, Hc, D = s.uniform("width", 0.12, 0.15), s.uniform("height", 0.075, 0.095), s.uniform("depth", 0.055, 0.075)
        rl, ll = s.uniform("lens_radius", 0.026, 0.036), s.uniform("lens_length", 0.04, 0.085)
    corner = s.uniform("corner_radius", 0.004, 0.012)
    edge = s.uniform("edge_radius", 0.002, 0.006)
    parts = [rounded_box((D / 2, W / 2, Hc / 2), label="body", corner=min(corner, D / 2 * 0.9),
                         edge=edge)]
    yl = s.uniform("lens_offset_y", -0.008, 0.014)
    zl = Hc * s.uniform("lens_offset_z", -0.1, 0.03)
    rl = min(rl, 0.47 * Hc)
    x0 = D / 2 - 0.004
    q = Profile(0.0, x0).to(rl, x0, "lens").to(rl, x0 + 0.35 * ll, "lens")
    if kind == "dslr":
        q.to(rl * 1.04, x0 + 0.4 * ll, "lens").to(rl * 1.04, x0 + 0.7 * ll, "lens")
        q.to(rl, x0 + 0.75 * ll, "lens")
    q.to(rl, x0 + ll, "lens").to(rl - 0.002, x0 + ll, "lens").to(rl - 0.002, x0 + ll - 0.003, "lens")
    q.to(0.0, x0 + ll - 0.003, "lens")
    ribs = s.uniform("lens_ribs", 0.0, 0.02) if kind == "dslr" else 0.0
    parts.append(lathe(q, sections=48, axis="x",
                       modulate=lambda th, h: 1 + ribs * np.cos(30 * th) * ((h > x0 + 0.4 * ll) & (h < x0 + 0.7 * ll)))
                 .translate((0, yl, zl)))
    gw = s.uniform("grip_width", 0.022, 0.04) * (0.55 if kind == "compact" else 1.0)
    gy = -W / 2 + gw / 2 + 0.002
    if kind == "compact":
        gd = s.uniform("grip_depth", 0.003, 0.007)
        grip = blob((gd + 0.004, gw / 2, Hc * 0.36), label="grip", exponents=(0.5, 0.8),
                    center=(D / 2 - 0.004, gy, -0.002))
        z_top = Hc / 2
    else:
        gd = s.uniform("grip_depth", 0.015, 0.028)
        grip = blob(((D + gd) / 2, gw / 2, Hc * 0.47), label="grip", exponents=(0.55, 0.6),
                    center=(gd / 2, gy, -0.003))
        z_top = Hc / 2
    parts.append(grip)
    br = s.uniform("button_radius", 0.0035, 0.0055)
    bx = D / 2 - 0.008 if kind == "compact" else D / 2 + gd * 0.3 - br - 0.004
    parts.append(cylinder(br, (bx, gy, z_top - 0.004), (bx, gy, z_top + 0.0025), label="button", sections=20))
    if kind == "dslr":
        vh = s.uniform("viewfinder_height", 0.014, 0.024)
        vw = s.uniform("viewfinder_width", 0.04, 0.055)
        pts = []
        for z, w, d in ((Hc / 2 - 0.004, vw, D * 0.8), (Hc / 2 + vh, vw * 0.55, D * 0.5)):
            for sx in (-1, 1):
                for sy in (-1, 1):
                    pts.append((sx * d / 2, yl + sy * w / 2, z))
        parts.append(hull(np.array(pts), label="viewfinder"))
        if s.flag("mode_dial", 0.6):
            dr = s.uniform("dial_radius", 0.009, 0.013)
            parts.append(cylinder(dr, (-D * 0.1, W / 2 - dr - 0.008, Hc / 2 - 0.003),
                                  (-D * 0.1, W / 2 - dr - 0.008, Hc / 2 + 0.006), label="button", sections=24))
    return Assembly(parts)


def eyeglasses(s: Sampler) -> Assembly:
    """Eyeglasses, unfolded: lenses in the xz-plane (front faces +y), temples running back
    towards −y and bending down at the ear; bridge over the nose at x = 0."""
    a = s.uniform("lens_half_width", 0.024, 0.029)
    b = s.uniform("lens_half_height", 0.015, 0.024)
    p_ = s.uniform("lens_shape", 2.0, 4.5)
    gap = s.uniform("bridge_gap", 0.014, 0.022)
    rim_w, rim_t = s.uniform("rim_width", 0.0015, 0.0045), s.uniform("rim_depth", 0.0022, 0.006)
    lens_t = min(s.uniform("lens_thickness", 0.0015, 0.0025), 0.8 * rim_t)
    cx = gap / 2 + rim_w + a
    parts = []
    for sx in (-1, 1):
        outer = superellipse_outline(a + rim_w, b + rim_w, p_, 72, center=(sx * cx, 0.0))
        inner = superellipse_outline(a, b, p_, 72, center=(sx * cx, 0.0))
        rim = extrude([outer, inner[::-1]], rim_t, label="rim").translate((0, 0, -rim_t / 2))
        parts.append(rim.transform(XZ_PLANE))
        lens = extrude([superellipse_outline(a + 0.5 * rim_w, b + 0.5 * rim_w, p_, 72, center=(sx * cx, 0.0))],
                       lens_t, label="lens").translate((0, 0, -lens_t / 2))
        parts.append(lens.transform(XZ_PLANE))

    def half_width_at(z: float, half_a: float, half_b: float) -> float:
        return half_a * max(1.0 - abs(z / half_b) ** p_, 0.0) ** (1 / p_)

    zb = b * s.uniform("bridge_height", 0.2, 0.5)
    xb = cx - half_width_at(zb, a + rim_w, b + rim_w) + 0.5 * rim_w
    arch = s.uniform("bridge_arch", 0.002, 0.008)
    br = min(s.uniform("bridge_radius", 0.0012, 0.0025), 0.45 * rim_w + 0.0008)
    path = bezier([(-xb, 0, zb), (-xb / 2, 0, zb + arch), (xb / 2, 0, zb + arch), (xb, 0, zb)], 16)
    parts.append(sweep(path, br, label="bridge", sides=12, binormal=(0, 1, 0)))
    tl = s.uniform("temple_length", 0.12, 0.145)
    drop = s.uniform("temple_drop", 0.018, 0.035)
    splay = s.uniform("temple_splay", 0.0, 0.006)
    th, tw = s.uniform("temple_half_height", 0.0015, 0.0035), s.uniform("temple_half_width", 0.0008, 0.0014)
    zt = b * s.uniform("temple_height", 0.3, 0.6)
    th = min(th, 0.45 * (b - zt) + rim_w)
    for sx in (-1, 1):
        x0 = cx + half_width_at(zt, a + rim_w, b + rim_w) - 0.5 * rim_w
        straight = np.array([(x0 + splay * u, -u * (tl - 0.035), zt) for u in np.linspace(0, 1, 10)])
        p0 = straight[-1]
        bend = bezier([p0, p0 + (splay * 0.1, -0.025, 0), p0 + (splay * 0.15, -0.035, -drop)], 10)[1:]
        pts = np.concatenate([straight, bend])
        pts[:, 0] *= sx
        parts.append(sweep(pts, th, tw, label="temple", sides=12, exponent=3.0, binormal=(1, 0, 0),
                           round_ends=(False, True)))
    return Assembly(parts)


def light_bulb(s: Sampler) -> Assembly:
    """Light bulb, axis +z: screw base (threads, contact) at the bottom, neck, glass bulb on
    top; A (pear), globe, candle or reflector shape."""
    kind = s.choice("kind", ["A", "globe", "candle", "reflector"], weights=[0.4, 0.2, 0.2, 0.2])
    small = kind == "candle" or s.flag("small_base", 0.15)
    rb = 0.0068 if small else 0.0132
    pitch = 0.0028 if small else 0.0036
    Lbase = s.uniform("base_length", *((0.017, 0.02) if small else (0.021, 0.025)))
    amp = 0.0005 if small else 0.0008
    p = Profile(0.0, 0.0).to(0.0025, 0.0, "base").to(0.0025, 0.0015, "base")
    p.to(rb * 0.65, 0.0035, "base").to(rb * 0.85, 0.0045, "base")
    h0 = 0.005
    for h in np.arange(h0, Lbase - 0.002, pitch / 6):
        p.to(rb - amp + amp * np.cos(2 * PI * (h - h0) / pitch), h, "base")
    p.to(rb * 1.02, Lbase, "base")
    if kind == "A":
        R = s.uniform("glass_radius", 0.026, 0.034)
        H = s.uniform("height", 0.095, 0.12)
        hc = H - R
        hs, rs = smooth_curve([Lbase, Lbase + 0.008, Lbase + 0.45 * (hc - Lbase), hc],
                              [rb * 1.02, rb * 1.12, 0.72 * R, R], 14)
        for h, r in zip(hs[1:], rs[1:]):
            p.to(r, h, "neck" if h < Lbase + 0.01 else "bulb")
        p.arc(0.0, hc, R, 0.0, PI / 2, "bulb", n=10)
    elif kind == "globe":
        R = s.uniform("glass_radius", 0.038, 0.058)
        neck = s.uniform("neck_length", 0.006, 0.012)
        rn = rb * 1.25
        hc = Lbase + neck + np.sqrt(R**2 - rn**2)
        p.to(rb * 1.1, Lbase + 0.4 * neck, "neck").to(rn, Lbase + neck, "neck")
        a0 = -np.arcsin(np.sqrt(R**2 - rn**2) / R)
        p.arc(0.0, hc, R, a0, PI / 2, "bulb", n=16)
    elif kind == "candle":
        R = s.uniform("glass_radius", 0.016, 0.019)
        H = s.uniform("height", 0.09, 0.1)
        Lg = H - Lbase
        hs, rs = smooth_curve([Lbase, Lbase + 0.006, Lbase + 0.25 * Lg, Lbase + 0.55 * Lg,
                               H - 0.006, H - 0.0005],
                              [rb * 1.02, rb * 1.15, R, 0.95 * R, 0.004, 0.0008], 18)
        for h, r in zip(hs[1:], rs[1:]):
            p.to(r, h, "neck" if h < Lbase + 0.007 else "bulb")
    else:
        R = s.uniform("glass_radius", 0.03, 0.05)
        H = s.uniform("height", 0.08, 0.12)
        dome = 0.35 * R
        hs, rs = smooth_curve([Lbase, Lbase + 0.008, H - dome - 0.004, H - dome],
                              [rb * 1.02, rb * 1.15, 0.97 * R, R], 14)
        for h, r in zip(hs[1:], rs[1:]):
            p.to(r, h, "neck" if h < Lbase + 0.009 else "bulb")
        for u in np.linspace(0.0, 1.0, 8)[1:]:
            p.to(R * np.cos(u * PI / 2), H - dome + dome * np.sin(u * PI / 2), "bulb")
    p.to(0.0, p.last[1], "bulb")
    return Assembly([lathe(p, sections=48)])


def mouse(s: Sampler) -> Assembly:
    """Computer mouse: front (buttons, wheel) towards +x, top +z; split left/right buttons,
    scroll wheel in a slot, optional thumb buttons on the +y side."""
    L = s.uniform("length", 0.095, 0.13)
    W = s.uniform("width", 0.055, 0.072)
    H = s.uniform("height", 0.03, 0.043)
    u_peak = s.uniform("hump_position", -0.4, 0.0)
    c_h = s.uniform("hump_falloff", 0.25, 0.45)
    k_t = s.uniform("front_taper", -0.15, 0.05)
    pinch = s.uniform("waist", 0.0, 0.12)
    bot = 0.004

    def h_top(u: np.ndarray) -> np.ndarray:
        return H * np.maximum(1.0 - c_h * (u - u_peak) ** 2, 0.35)

    def half_w(u: np.ndarray) -> np.ndarray:
        return W / 2 * (1 + k_t * (u + 1) / 2) * (1 - pinch * np.exp(-((u - 0.1) / 0.3) ** 2))

    # unit sphere as a lathe about x (rings at constant x), then warped: a ring-aligned grid,
    # so the button outline follows grid lines
    uu = -np.cos(np.linspace(0.0, PI, 44))
    unit = lathe(np.stack([np.sqrt(np.clip(1 - uu**2, 0.0, None)), uu], 1), "body", sections=64, axis="x")
    lb = L * s.uniform("button_fraction", 0.32, 0.45)
    u_split = (L / 2 - lb) / (L / 2)
    theta_lo = np.radians(s.uniform("button_side_angle_deg", 25.0, 45.0))
    unit = unit.relabel_where(
        lambda c, n: (c[:, 0] > u_split)
        & (np.arctan2(c[:, 2], c[:, 1]) > theta_lo) & (np.arctan2(c[:, 2], c[:, 1]) < PI - theta_lo),
        "button")
    d = unit.vertices
    u, v, w = d[:, 0], d[:, 1], d[:, 2]
    verts = np.stack([L / 2 * u, half_w(u) * v, np.where(w >= 0, h_top(u) * w, bot * w)], 1)
    body = Part(verts, unit.faces, unit.labels)
    parts = [body]
    rw, ww = s.uniform("wheel_radius", 0.008, 0.011), s.uniform("wheel_width", 0.006, 0.008)
    xw = L / 2 - lb * s.uniform("wheel_position", 0.35, 0.5)
    zs = float(h_top(np.array([xw / (L / 2)]))[0] * np.sqrt(max(1 - (xw / (L / 2)) ** 2, 0.0)))
    cutters = [box((2 * rw + 0.003, ww + 0.0015, 0.03), label="body", center=(xw, 0, zs + 0.015 - 0.004)),
               box((L, 0.0009, 0.03), label="body", center=(xw + L / 2, 0, zs + 0.015 - 0.002))]
    wheel = Profile(0.0, -ww / 2).to(rw * 0.92, -ww / 2, "wheel").to(rw, -ww / 2 + 0.001, "wheel")
    wheel.to(rw, ww / 2 - 0.001, "wheel").to(rw * 0.92, ww / 2, "wheel").to(0.0, ww / 2, "wheel")
    after = [lathe(wheel, sections=32, axis="y", modulate=lambda th, h: 1 + 0.03 * np.cos(16 * th))
             .translate((xw, 0, zs + s.uniform("wheel_protrusion", 0.0015, 0.003) - rw))]
    if s.flag("side_buttons", 0.4):
        zb = 0.45 * H
        for xb in (-0.004, 0.014):
            ub = xb / (L / 2)
            wb = min(zb / float(h_top(np.array([ub]))[0]), 0.95)
            yb = float(half_w(np.array([ub]))[0]) * np.sqrt(max(1 - ub**2 - wb**2, 0.0))
            after.append(blob((0.0075, 0.0025, 0.0035), label="button", exponents=(0.5, 0.5),
                              center=(xb, yb - 0.0008, zb)))
    return Assembly(parts, cutters, after)


def phone(s: Sampler) -> Assembly:
    """Smartphone: long axis x (top edge +x), screen facing +z, side buttons on ±y, camera
    bump on the back (−z) near the top."""
    L, W = s.uniform("length", 0.13, 0.165), s.uniform("width", 0.063, 0.078)
    T = s.uniform("thickness", 0.007, 0.0095)
    rc = s.uniform("corner_radius", 0.005, 0.011)
    re = min(s.uniform("edge_radius", 0.0015, 0.004), 0.45 * T)
    bezel = s.uniform("bezel", 0.0015, 0.005)
    proud = s.uniform("screen_proud", 0.0002, 0.0004)
    parts = [rounded_box((L / 2, W / 2, T / 2), label="body", corner=rc, edge=re, n_corner=8)]
    scr = extrude([rounded_rect(L / 2 - bezel, W / 2 - bezel, max(rc - bezel, 0.001))], 0.001 + proud,
                  label="screen")
    parts.append(scr.translate((0, 0, T / 2 - 0.001)))
    bh = min(0.003, 0.4 * T)
    prot = s.uniform("button_protrusion", 0.0006, 0.001)
    y_side = W / 2 - 0.001
    lv = s.uniform("volume_length", 0.01, 0.02)
    xv = L / 2 - s.uniform("volume_position", 0.025, 0.045)
    n_vol = 2 if s.flag("two_volume_buttons", 0.6) else 1
    for i in range(n_vol):
        parts.append(rounded_box((lv / 2, (0.001 + prot) / 2, bh / 2), label="button", corner=0.0008, edge=0.0005,
                                 center=(xv - i * (lv + 0.004), y_side + (0.001 + prot) / 2, 0)))
    xp = L / 2 - s.uniform("power_position", 0.03, 0.05)
    parts.append(rounded_box((0.006, (0.001 + prot) / 2, bh / 2), label="button", corner=0.0008, edge=0.0005,
                             center=(xp, -y_side - (0.001 + prot) / 2, 0)))
    cs = s.uniform("camera_size", 0.018, 0.035)
    cp = s.uniform("camera_protrusion", 0.0008, 0.002)
    ccx, ccy = L / 2 - 0.006 - cs / 2, W / 2 - 0.006 - cs / 2
    bump = extrude([rounded_rect(cs / 2, cs / 2, cs * s.uniform("camera_roundness", 0.15, 0.5))], cp + 0.001,
                   label="camera")
    parts.append(bump.translate((ccx, ccy, -T / 2 - cp)))
    n_lens = s.integer("lenses", 1, 3)
    lr = min(s.uniform("lens_radius", 0.003, 0.0055), cs / 4.5)
    spots = [(-1, 1), (1, 1), (-1, -1)][:n_lens] if n_lens > 1 else [(0, 0)]
    for sx, sy in spots:
        cx, cy = ccx + sx * cs / 4.4, ccy + sy * cs / 4.4
        parts.append(cylinder(lr, (cx, cy, -T / 2 - cp + 0.0005), (cx, cy, -T / 2 - cp - 0.0006),
                              label="camera", sections=24))
    return Assembly(parts)


def game_controller(s: Sampler) -> Assembly:
    """Gamepad: face (buttons, sticks) up +z, width along x, grips towards −y (the player),
    shoulder triggers at +y. Stick layout offset (Xbox-like) or symmetric (PlayStation-like)."""
    bx, by, bz = s.uniform("body_half_width", 0.038, 0.048), s.uniform("body_half_depth", 0.021, 0.028), \
        s.uniform("body_half_height", 0.011, 0.015)
    lx, lr = s.uniform("lobe_offset", 0.038, 0.048), s.uniform("lobe_radius", 0.025, 0.031)
    parts = [rounded_box((bx, by, bz), label="body", corner=0.012, edge=0.6 * bz, center=(0, 0.004, 0))]
    ztop = 1.05 * bz
    for sx in (-1, 1):
        parts.append(blob((lr, lr, ztop), label="body", exponents=(0.45, 1.0), center=(sx * lx, 0, 0)))
    gl, gdrop = s.uniform("grip_length", 0.04, 0.058), s.uniform("grip_drop", 0.006, 0.016)
    spread = s.uniform("grip_spread", 0.004, 0.014)
    g0, g1 = 0.78 * lr, s.uniform("grip_end_radius", 0.015, 0.019)
    for sx in (-1, 1):
        path = np.array([(sx * lx, -0.004, -0.002), (sx * (lx + 0.5 * spread), -0.5 * gl, -0.6 * gdrop),
                         (sx * (lx + spread), -gl, -gdrop)])
        path = bezier(path, 10)
        u = np.linspace(0, 1, len(path))
        parts.append(sweep(path, (g0 + (g1 - g0) * u) * 0.8, g0 + (g1 - g0) * u, label="grip", sides=20,
                           binormal=(0, 0, 1), round_ends=(False, True)))
    layout = s.choice("layout", ["offset", "symmetric"])
    br = s.uniform("button_radius", 0.0035, 0.0048)
    bd = s.uniform("button_spacing", 0.009, 0.012)
    sr = s.uniform("stick_radius", 0.009, 0.011)
    if layout == "offset":
        face_c, dpad_c = (lx + 0.002, 0.004), (-0.018, -0.012)
        sticks = [(-lx - 0.002, 0.004), (0.018, -0.012)]
    else:
        face_c, dpad_c = (lx, 0.002), (-lx, 0.002)
        sticks = [(-0.02, -0.014), (0.02, -0.014)]

    def stud(x: float, y: float, r: float, height: float, label: str, sections: int = 20) -> Part:
        return cylinder(r, (x, y, ztop - 0.005), (x, y, ztop + height), label=label, sections=sections)

    for dx, dy in ((bd, 0), (-bd, 0), (0, bd), (0, -bd)):
        parts.append(stud(face_c[0] + dx, face_c[1] + dy, br, 0.0025, "button"))
    arm, aw = s.uniform("dpad_arm", 0.019, 0.025), s.uniform("dpad_width", 0.0065, 0.008)
    for ex, ey in ((arm, aw), (aw, arm)):
        parts.append(box((ex, ey, 0.0068), label="button", center=(dpad_c[0], dpad_c[1], ztop - 0.0016)))
    for x, y in sticks:
        q = Profile(0.0, ztop - 0.006).to(0.0045, ztop - 0.006, "joystick").to(0.0045, ztop + 0.005, "joystick")
        q.to(sr, ztop + 0.0055, "joystick").to(sr, ztop + 0.0085, "joystick").to(0.6 * sr, ztop + 0.0095, "joystick")
        q.to(0.0, ztop + 0.0088, "joystick")
        parts.append(lathe(q, sections=32).translate((x, y, 0)))
    for sx in (-1, 1):
        parts.append(stud(sx * 0.009, 0.01, 0.0025, 0.0015, "button", 16))
        tr = blob((0.013, 0.009, 0.0065), label="trigger", exponents=(0.5, 0.5),
                  center=(sx * lx * 0.92, lr * 0.78, 0.45 * bz))
        parts.append(tr)
    return Assembly(parts)


def headphones(s: Sampler) -> Assembly:
    """Over-ear headphones: headband arc over +z in the xz-plane, ear cups at ±x with their
    cushions facing each other (towards the origin), sliders joining band and cups."""
    cup_r = s.uniform("cup_radius", 0.032, 0.046)
    oval = s.uniform("cup_oval", 1.0, 1.3)
    depth = s.uniform("cup_depth", 0.016, 0.028)
    ct = s.uniform("cushion_thickness", 0.01, 0.02)
    c_in = cup_r * s.uniform("cushion_inner_ratio", 0.45, 0.6)
    head = s.uniform("head_half_width", 0.055, 0.065)
    x_in = head + ct
    q = Profile(0.0, 0.0).to(cup_r * 0.97, 0.0, "earcup").to(cup_r, 0.003, "earcup")
    q.to(cup_r, 0.6 * depth, "earcup")
    for u in np.linspace(0.0, 1.0, 6)[1:]:
        q.to(cup_r * (1 - 0.3 * u**2), 0.6 * depth + 0.4 * depth * np.sin(u * PI / 2), "earcup")
    q.to(0.0, depth, "earcup")
    cup = lathe(q, sections=48, axis="x", scale=(1.0, oval)).translate((x_in, 0, 0))
    rr = min(0.45 * ct, 0.45 * (cup_r * 0.97 - c_in))
    loop = Profile(c_in + rr, -ct)
    loop.arc(cup_r * 0.97 - rr, -ct + rr, rr, -PI / 2, 0.0, "cushion", n=4)
    loop.to(cup_r * 0.97, 0.002, "cushion").to(c_in, 0.002, "cushion").to(c_in, -ct + rr, "cushion")
    loop.arc(c_in + rr, -ct + rr, rr, PI, 1.5 * PI, "cushion", n=4)
    pts, labs = loop.arrays()
    cushion = lathe(pts[:-1], labs, sections=48, closed=True, axis="x", scale=(1.0, oval)).translate((x_in, 0, 0))
    slider_len = s.uniform("slider_length", 0.01, 0.03)
    band_h = s.uniform("band_height", 0.075, 0.1)
    xb = x_in + 0.5 * depth
    zb = cup_r * oval + slider_len
    ta, tb = s.uniform("band_thickness", 0.0025, 0.005), s.uniform("band_half_width", 0.01, 0.018)
    th = np.linspace(0.0, PI, 48)
    band = np.stack([xb * np.cos(th), np.zeros_like(th), zb + band_h * np.sin(th)], 1)
    band = np.concatenate([[(xb, 0, zb - 0.004)], band, [(-xb, 0, zb - 0.004)]])
    parts = [sweep(band, ta, tb, label="headband", sides=20, exponent=3.5, binormal=(0, 1, 0))]
    if s.flag("band_pad", 0.5):  # a cushion under the top of the band
        off = ta + 0.003
        tp = np.linspace(0.25 * PI, 0.75 * PI, 20)
        pad = np.stack([(xb - off) * np.cos(tp), np.zeros_like(tp), zb + (band_h - off) * np.sin(tp)], 1)
        parts.append(sweep(pad, 0.004, 0.8 * tb, label="headband", sides=16, exponent=2.5, binormal=(0, 1, 0),
                           round_ends=(True, True)))
    for side in (1, -1):
        sl = sweep(np.array([(xb, 0, cup_r * oval - 0.006), (xb, 0, zb + 0.004)]), 0.003, 0.006,
                   label="slider", sides=12, exponent=3.0, binormal=(0, 1, 0))
        parts.append(sl if side > 0 else _mirror_x(sl))
        parts.append(cup if side > 0 else _mirror_x(cup))
        parts.append(cushion if side > 0 else _mirror_x(cushion))
    return Assembly(parts)
