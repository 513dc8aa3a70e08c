"""Generators of vessels and containers: bottle, cylinder bottle, mug, cup, bowl, wineglass,
teapot, lotion pump, trigger sprayer, frying pan.

All stand upright: axis +z, base at the bottom. Built in a frame with the base at z = 0;
:meth:`~.spec.CategorySpec.generate` then centres the bounding box at the origin.
Lengths in metres.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .geometry import (
    Part,
    Profile,
    bezier,
    blob,
    cylinder,
    hull,
    lathe,
    smooth_curve,
    sweep,
)
from .spec import Assembly, Sampler

PI = np.pi

# ----------------------------------------------------------------------------- shared shapes


def open_vessel(height: float, r_out: Callable[[float], float], wall: float, bottom: float,
                fillet: float, rim_band: float = 0.005, n: int = 18,
                body: str = "body") -> Profile:
    """Profile of an open vessel (mug, cup, pan): base, outer wall, rounded rim, interior.

    ``r_out(h)`` is the outer radius at height h ∈ [0, height]; the inner wall is ``wall``
    inside it; the floor is ``bottom`` thick. Faces within ``rim_band`` of the top are "rim".
    """
    p = Profile(0.0, 0.0)
    r0 = r_out(0.0)
    p.to(r0 - fillet, 0.0, "base")
    p.arc(r0 - fillet, fillet, fillet, -PI / 2, 0.0, "base", n=4)
    top = height - wall / 2
    for h in np.linspace(fillet, top, n)[1:]:
        p.to(r_out(h), h, "rim" if h > height - rim_band else body)
    cr = r_out(top) - wall / 2
    p.arc(cr, top, wall / 2, 0.0, PI, "rim", n=6)
    fi = 0.6 * fillet
    for h in np.linspace(top, bottom + fi, n)[1:]:
        p.to(r_out(h) - wall, h, "rim" if h > height - rim_band else "interior")
    p.arc(r_out(bottom + fi) - wall - fi, bottom + fi, fi, 0.0, -PI / 2, "interior", n=4)
    p.to(0.0, bottom, "interior")
    return p


def loop_handle(x_top: float, z_top: float, x_bot: float, z_bot: float, embed_top: float,
                embed_bot: float, reach: float, exponent: float, skew: float, a: float, b: float,
                *, label: str = "handle", n: int = 40) -> Part:
    """A handle loop in the xz-plane on the +x side, from (x_top, z_top) to (x_bot, z_bot).

    The loop is half a superellipse (``exponent`` 2 round, ~3.5 square) reaching ``reach``
    beyond the outermost attachment; ``skew`` > 0 bulges its upper half (an "ear").
    Both ends run horizontally into the wall to ``embed_*`` (x), so the flat end caps hide
    inside the wall. Section half-axes: ``a`` in the loop plane, ``b`` across it (y).
    """
    x0 = max(x_top, x_bot)
    zc, hz = 0.5 * (z_top + z_bot), 0.5 * (z_top - z_bot)
    th = np.linspace(PI / 2, -PI / 2, n)
    c, s = np.cos(th), np.sin(th)
    e = 2.0 / exponent
    xs = x0 + reach * np.sign(c) * np.abs(c) ** e * (1 + skew * s)
    zs = zc + hz * np.sign(s) * np.abs(s) ** e
    pts = [(embed_top, z_top), (0.5 * (embed_top + x0), z_top)]
    pts += list(zip(xs, zs))
    pts += [(0.5 * (embed_bot + x0), z_bot), (embed_bot, z_bot)]
    path = np.array([(x, 0.0, z) for x, z in pts])
    return sweep(path, a, b, label=label, sides=16, exponent=2.0, binormal=(0, 1, 0))


def _surface_height(profile_pts: np.ndarray, r: float) -> float:
    """Highest profile height among points at radius ≥ r (outer surface above r)."""
    pts = profile_pts[profile_pts[:, 0] >= r]
    return float(pts[:, 1].max()) if len(pts) else 0.0


def _bottle_body(height: float, radius: float, neck_r: float, shoulder: float,
                 neck_top: float, *, waist: float = 0.0, fillet: float = 0.004,
                 neck_label: str = "neck", shoulder_exp: float = 2.0) -> Profile:
    """Base, straight body (optional waist), quarter-superellipse shoulder, neck to neck_top.

    The profile closes on the axis at ``neck_top`` (the caller puts a cap or collar there).
    """
    h_sh = height - shoulder
    p = Profile(0.0, 0.0)
    p.to(radius - fillet, 0.0, "base")
    p.arc(radius - fillet, fillet, fillet, -PI / 2, 0.0, "base", n=4)
    for h in np.linspace(fillet, h_sh, 14)[1:]:
        u = (h - fillet) / max(h_sh - fillet, 1e-6)
        r = radius - waist * np.exp(-((u - 0.55) / 0.18) ** 2)
        p.to(r, h, "base" if h < 0.012 else "body")
    q = shoulder_exp
    for u in np.linspace(0.0, 1.0, 12)[1:]:
        r = neck_r + (radius - neck_r) * (1 - u**q) ** (1 / q)
        p.to(r, h_sh + u * shoulder, "body" if u < 0.6 else neck_label)
    p.to(neck_r, neck_top, neck_label)
    p.to(0.0, neck_top, neck_label)
    return p


# ----------------------------------------------------------------------------- categories


def bottle(s: Sampler) -> Assembly:
    """Water, wine or soda bottle: base, body, neck (upper shoulder + neck), screw cap."""
    kind = s.choice("kind", ["water", "wine", "soda"], weights=[0.4, 0.3, 0.3])
    if kind == "wine":
        H = s.uniform("height", 0.28, 0.315)
        R = s.uniform("radius", 0.035, 0.042)
        rn = s.uniform("neck_radius", 0.0135, 0.0155)
        shoulder = s.uniform("shoulder", 0.04, 0.07)
        neck = s.uniform("neck_length", 0.065, 0.09)
        cap_h = s.uniform("cap_height", 0.03, 0.05)
        waist = s.record("waist", 0.0)
        qe = s.uniform("shoulder_shape", 1.6, 2.4)
    elif kind == "water":
        H = s.uniform("height", 0.18, 0.26)
        R = s.uniform("radius", 0.03, 0.04)
        rn = s.uniform("neck_radius", 0.0115, 0.0145)
        shoulder = s.uniform("shoulder", 0.03, 0.055)
        neck = s.uniform("neck_length", 0.008, 0.02)
        cap_h = s.uniform("cap_height", 0.012, 0.022)
        waist = s.uniform("waist", 0.0, 0.004)
        qe = s.uniform("shoulder_shape", 1.5, 2.6)
    else:
        H = s.uniform("height", 0.2, 0.3)
        R = s.uniform("radius", 0.032, 0.045)
        rn = s.uniform("neck_radius", 0.0115, 0.014)
        shoulder = s.uniform("shoulder", 0.055, 0.09)
        neck = s.uniform("neck_length", 0.012, 0.02)
        cap_h = s.uniform("cap_height", 0.012, 0.02)
        waist = s.uniform("waist", 0.002, 0.005)
        qe = s.uniform("shoulder_shape", 1.1, 1.6)
    square = s.flag("square", 0.25 if kind != "wine" else 0.0)
    sq_p = s.uniform("squareness", 2.6, 4.0) if square else 2.0
    cap_r = rn + s.uniform("cap_overhang", 0.001, 0.003)
    h_cap0 = H - cap_h
    neck_top = h_cap0 + 0.004
    body_top = h_cap0 - neck  # where the shoulder ends
    prof = _bottle_body(body_top, R, rn, shoulder, neck_top, waist=waist, shoulder_exp=qe)
    h_body = body_top - shoulder

    def squarish(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        if sq_p == 2.0:
            return np.ones_like(theta)
        f = (np.abs(np.cos(theta)) ** sq_p + np.abs(np.sin(theta)) ** sq_p) ** (-1 / sq_p)
        w = np.clip(1.0 - (h - h_body) / (0.6 * shoulder), 0.0, 1.0)
        return 1.0 + w * (f - 1.0)

    body = lathe(prof, sections=48, modulate=squarish)
    parts = [body]
    # support ring (water/soda) below the cap
    if kind != "wine":
        ring = Profile(0.0, h_cap0 - 0.006).to(rn + 0.003, h_cap0 - 0.006, "neck")
        ring.to(rn + 0.003, h_cap0 - 0.0045, "neck").to(0.0, h_cap0 - 0.0045, "neck")
        parts.append(lathe(ring, sections=48))
    fc = min(0.0015, cap_h / 4)
    cap = Profile(0.0, h_cap0).to(cap_r, h_cap0, "cap").to(cap_r, H - fc, "cap")
    cap.arc(cap_r - fc, H - fc, fc, 0.0, PI / 2, "cap", n=3).to(0.0, H, "cap")
    ridges = 0.0 if kind == "wine" else 0.03

    def knurl(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        return 1.0 + ridges * np.cos(24 * theta) * (h < H - fc)

    parts.append(lathe(cap, sections=48, modulate=knurl))
    return Assembly(parts)


def cylinder_bottle(s: Sampler) -> Assembly:
    """Straight cylindrical bottle (thermos, sports bottle): base, body, cap (flat or domed)."""
    H = s.uniform("height", 0.12, 0.26)
    R = s.uniform("radius", 0.025, 0.04)
    f = s.uniform("fillet", 0.002, 0.006)
    cap_h = s.uniform("cap_height", 0.02, 0.05)
    cap_ratio = s.uniform("cap_ratio", 0.86, 1.03)
    dome = s.uniform("dome", 0.0, 0.012) if s.flag("domed_cap", 0.35) else 0.0
    groove = s.uniform("groove", 0.002, 0.005)
    h_cap0 = H - cap_h - dome
    rc = R * cap_ratio
    rn = min(R, rc) - 0.0015
    p = Profile(0.0, 0.0)
    p.to(R - f, 0.0, "base").arc(R - f, f, f, -PI / 2, 0.0, "base", n=4)
    p.to(R, 0.012, "base")
    for h in np.linspace(0.012, h_cap0 - groove, 10)[1:]:
        p.to(R, h, "body")
    p.to(rn, h_cap0 - 0.3 * groove, "body").to(rn, h_cap0 + 0.002, "body").to(0.0, h_cap0 + 0.002, "body")
    body = lathe(p, sections=48)
    fc = min(0.003, cap_h / 4)
    c = Profile(0.0, h_cap0).to(rc, h_cap0, "cap").to(rc, h_cap0 + cap_h - fc, "cap")
    c.arc(rc - fc, h_cap0 + cap_h - fc, fc, 0.0, PI / 2, "cap", n=3)
    if dome > 0:
        rr, hh = smooth_curve([0.0, 0.6, 1.0], [rc - fc, 0.6 * (rc - fc), 0.0], 8)
        for u, r in zip(rr, hh):
            c.to(r, h_cap0 + cap_h + dome * np.sin(u * PI / 2), "cap")
    c.to(0.0, H, "cap")
    ridges = s.uniform("cap_ridges", 0.0, 0.025)

    def knurl(theta: np.ndarray, h: np.ndarray) -> np.ndarray:
        return 1.0 + ridges * np.cos(24 * theta) * (h < h_cap0 + cap_h - fc)

    return Assembly([body, lathe(c, sections=48, modulate=knurl)])


def mug(s: Sampler) -> Assembly:
    """Mug: straight, tapered or barrel wall, thick rim, round / square / ear handle on +x."""
    H = s.uniform("height", 0.08, 0.108)
    R = s.uniform("top_radius", 0.036, 0.046)
    ratio = s.uniform("bottom_ratio", 0.82, 1.04)
    bulge = s.uniform("bulge", -0.03, 0.08)
    t = s.uniform("wall", 0.0035, 0.006)
    tb = s.uniform("bottom_thickness", 0.006, 0.01)
    f = s.uniform("foot_fillet", 0.003, 0.007)

    def r_out(h: float) -> float:
        u = h / H
        return R * (ratio + (1 - ratio) * u) + bulge * R * np.sin(PI * u)

    body = lathe(open_vessel(H, r_out, t, tb, f), sections=48)
    style = s.choice("handle_style", ["round", "square", "ear"])
    zt = H * s.uniform("handle_top", 0.7, 0.84)
    zb = H * s.uniform("handle_bottom", 0.16, 0.32)
    reach = s.uniform("handle_reach", 0.022, 0.034)
    a = s.uniform("handle_thickness", 0.0035, 0.0055)
    b = s.uniform("handle_width", 0.004, 0.0075)
    exponent = {"round": 2.0, "square": 3.2, "ear": 2.2}[style]
    skew = s.uniform("handle_skew", 0.15, 0.35) if style == "ear" else 0.0
    handle = loop_handle(r_out(zt), zt, r_out(zb), zb, r_out(zt) - t / 2, r_out(zb) - t / 2,
                         reach, exponent, skew, a, b)
    return Assembly([body, handle])


def cup(s: Sampler) -> Assembly:
    """Cup: tumbler, paper cup (thin, strongly tapered) or teacup (curved wall, small handle)."""
    style = s.choice("style", ["tumbler", "paper", "teacup"], weights=[0.4, 0.3, 0.3])
    if style == "tumbler":
        H, R = s.uniform("height", 0.09, 0.135), s.uniform("top_radius", 0.033, 0.044)
        ratio, k = s.uniform("bottom_ratio", 0.72, 0.9), 1.0
        t, tb = s.uniform("wall", 0.002, 0.0035), s.uniform("bottom_thickness", 0.004, 0.008)
        f = s.uniform("foot_fillet", 0.002, 0.005)
    elif style == "paper":
        H, R = s.uniform("height", 0.08, 0.115), s.uniform("top_radius", 0.034, 0.045)
        ratio, k = s.uniform("bottom_ratio", 0.62, 0.76), 1.0
        t, tb = s.uniform("wall", 0.0015, 0.0022), s.uniform("bottom_thickness", 0.003, 0.005)
        f = s.uniform("foot_fillet", 0.0015, 0.0025)
    else:
        H, R = s.uniform("height", 0.055, 0.072), s.uniform("top_radius", 0.038, 0.047)
        ratio, k = s.uniform("bottom_ratio", 0.5, 0.62), s.uniform("curvature", 0.5, 0.75)
        t, tb = s.uniform("wall", 0.0025, 0.0035), s.uniform("bottom_thickness", 0.004, 0.006)
        f = s.uniform("foot_fillet", 0.003, 0.005)

    def r_out(h: float) -> float:
        return R * (ratio + (1 - ratio) * (h / H) ** k)

    parts = [lathe(open_vessel(H, r_out, t, tb, f, rim_band=0.004), sections=48)]
    if style == "teacup":
        zt, zb = H * s.uniform("handle_top", 0.62, 0.76), H * s.uniform("handle_bottom", 0.32, 0.42)
        reach = s.uniform("handle_reach", 0.014, 0.02)
        a, b = s.uniform("handle_thickness", 0.0025, 0.0032), s.uniform("handle_width", 0.003, 0.0045)
        parts.append(loop_handle(r_out(zt), zt, r_out(zb), zb, r_out(zt) - t / 2,
                                 r_out(zb) - t / 2, reach, 2.2,
                                 s.uniform("handle_skew", 0.1, 0.3), a, b))
    return Assembly(parts)


def bowl(s: Sampler) -> Assembly:
    """Bowl: superellipse wall (round to flat-sided), foot ring, rounded rim."""
    R = s.uniform("radius", 0.06, 0.1)
    H = R * s.uniform("height_ratio", 0.45, 0.8)
    p_ = s.uniform("shape", 2.0, 3.2)
    Rf = R * s.uniform("foot_ratio", 0.35, 0.5)
    fh = s.uniform("foot_height", 0.004, 0.01)
    t = s.uniform("wall", 0.003, 0.006)
    tb = s.uniform("bottom_thickness", 0.004, 0.008)
    e = 2.0 / p_
    phi0 = np.arcsin((Rf / R) ** (p_ / 2))
    depth = (H - fh) / np.cos(phi0) ** e
    prof = Profile(0.0, 0.002)
    fw = min(0.004, 0.3 * Rf)
    prof.to(Rf - fw, 0.002, "base").to(Rf - fw, 0.0, "base").to(Rf, 0.0, "base").to(Rf, fh, "base")
    for phi in np.linspace(phi0, PI / 2, 22)[1:]:
        r, h = R * np.sin(phi) ** e, H - depth * np.cos(phi) ** e
        prof.to(r, h, "rim" if h > H - 0.005 else "body")
    prof.arc(R - t / 2, H, t / 2, 0.0, PI, "rim", n=6)
    floor = fh + tb
    for phi in np.linspace(PI / 2, 0.0, 22)[1:]:
        r, h = (R - t) * np.sin(phi) ** e, H - (H - floor) * np.cos(phi) ** e
        prof.to(r, h, "rim" if h > H - 0.005 else "interior")
    return Assembly([lathe(prof, sections=56)])


def wineglass(s: Sampler) -> Assembly:
    """Wine glass: conical foot, thin stem (optional knop), tulip or round bowl."""
    Rf = s.uniform("foot_radius", 0.03, 0.042)
    ft = s.uniform("foot_thickness", 0.003, 0.005)
    rise = s.uniform("foot_rise", 0.003, 0.009)
    rs = s.uniform("stem_radius", 0.0035, 0.005)
    Ls = s.uniform("stem_length", 0.05, 0.095)
    Hb = s.uniform("bowl_height", 0.075, 0.11)
    Rb = s.uniform("bowl_radius", 0.034, 0.048)
    rim_ratio = s.uniform("rim_ratio", 0.72, 1.0)
    smax = s.uniform("widest_at", 0.35, 0.62)
    t = s.uniform("wall", 0.0015, 0.0025)
    knop = s.flag("knop", 0.3)
    p = Profile(0.0, 0.0)
    p.to(Rf - 0.0015, 0.0, "base").arc(Rf - 0.0015, 0.0015, 0.0015, -PI / 2, PI / 2, "base", n=4)
    h_stem0 = ft + rise
    p.to(rs * 2.6, h_stem0, "base")
    p.to(rs * 1.6, h_stem0 + 0.003, "stem").to(rs * 1.15, h_stem0 + 0.007, "stem")
    h_bowl = h_stem0 + Ls
    hs = np.linspace(h_stem0 + 0.012, h_bowl - 0.004, 12)
    for h in hs:
        bump = 1.0 + (0.7 * np.exp(-((h - (h_stem0 + 0.45 * Ls)) / 0.005) ** 2) if knop else 0.0)
        p.to(rs * bump, h, "stem")
    ss, rr = smooth_curve([0.0, 0.1, smax, 1.0], [rs * 1.3, 0.55 * Rb, Rb, Rb * rim_ratio], 24)
    p.to(rs * 1.3, h_bowl, "stem")
    for u, r in zip(ss[1:], rr[1:]):
        h = h_bowl + u * Hb
        p.to(r, h, "rim" if h > h_bowl + Hb - 0.005 else "bowl")
    top = h_bowl + Hb
    p.arc(rr[-1] - t / 2, top, t / 2, 0.0, PI, "rim", n=5)
    floor_u = s.uniform("floor", 0.12, 0.2)
    keep = ss >= floor_u
    for u, r in zip(ss[keep][::-1], rr[keep][::-1]):
        h = h_bowl + u * Hb
        p.to(r - t, h, "rim" if h > top - 0.005 else "interior")
    p.to(0.0, h_bowl + ss[keep][0] * Hb, "interior")
    return Assembly([lathe(p, sections=48)])


def teapot(s: Sampler) -> Assembly:
    """Teapot: superellipse body on a foot, domed lid with knob, curved spout (+x), loop
    handle (−x)."""
    R = s.uniform("radius", 0.055, 0.078)
    Hb = s.uniform("body_height", 0.085, 0.13)
    pe = s.uniform("body_shape", 1.7, 2.6)
    r_open = R * s.uniform("opening_ratio", 0.4, 0.58)
    r_foot = R * s.uniform("foot_ratio", 0.55, 0.75)
    fh = s.uniform("foot_height", 0.004, 0.008)
    e = 2.0 / pe
    # body outline: r = R cos^e(phi), h = hc + (Hb/2) sin^e(phi)
    phi0 = -np.arccos((r_foot / R) ** (1 / e))
    phi1 = np.arccos((r_open / R) ** (1 / e))
    hc = fh + 0.5 * Hb * np.abs(np.sin(phi0)) ** e
    phis = np.linspace(phi0, phi1, 28)
    rs = R * np.cos(phis) ** e
    hs = hc + 0.5 * Hb * np.sign(np.sin(phis)) * np.abs(np.sin(phis)) ** e
    h_top = float(hs[-1])
    p = Profile(0.0, 0.0).to(r_foot - 0.003, 0.0, "base").to(r_foot, 0.0, "base")
    for r, h in zip(rs, hs):
        p.to(r, h, "base" if h < fh + 0.002 else "body")
    p.to(0.0, h_top, "body")
    body = lathe(p, sections=48)

    def r_at(h: float) -> float:  # outer radius of the body at height h
        return float(np.interp(h, hs, rs))

    # lid + knob
    lid_h = s.uniform("lid_height", 0.008, 0.022)
    over = s.uniform("lid_overhang", 0.002, 0.005)
    lid = Profile(0.0, h_top - 0.002).to(r_open + over, h_top - 0.002, "lid")
    lid.to(r_open + over, h_top + 0.002, "lid")
    for u in np.linspace(0.0, 1.0, 8)[1:]:
        lid.to((r_open + over) * np.cos(u * PI / 2), h_top + 0.002 + lid_h * np.sin(u * PI / 2), "lid")
    knob_r = s.uniform("knob_radius", 0.007, 0.012)
    stem_r, stem_h = 0.45 * knob_r, s.uniform("knob_stem", 0.002, 0.006)
    k0 = h_top + lid_h - 0.002
    kc = k0 + stem_h + knob_r * 0.8
    knob = Profile(0.0, k0).to(stem_r, k0, "knob").to(stem_r, k0 + stem_h, "knob")
    a0 = np.arcsin(np.clip((k0 + stem_h - kc) / knob_r, -1, 1))
    knob.arc(0.0, kc, knob_r, a0, PI / 2, "knob", n=8)
    parts = [body, lathe(lid, sections=48), lathe(knob, sections=32)]
    # spout
    L = s.uniform("spout_length", 0.055, 0.095)
    z0 = hc - 0.15 * Hb
    tip_z = h_top * s.uniform("spout_tip_height", 0.82, 1.02)
    r0, r1 = s.uniform("spout_root_radius", 0.011, 0.016), s.uniform("spout_tip_radius", 0.0045, 0.007)
    ctrl = [(0.45 * R, 0, z0), (R + 0.25 * L, 0, z0 + 0.005), (R + 0.6 * L, 0, z0 + 0.45 * (tip_z - z0)),
            (R + L, 0, tip_z)]
    path = bezier(ctrl, 30)
    u = np.linspace(0, 1, len(path))
    parts.append(sweep(path, r0 + (r1 - r0) * u**0.8, label="spout", sides=16, binormal=(0, 1, 0)))
    # handle on -x: build on +x then mirror
    zt = hc + 0.5 * Hb * s.uniform("handle_top", 0.45, 0.7)
    zb = hc - 0.5 * Hb * s.uniform("handle_bottom", 0.25, 0.5)
    reach = s.uniform("handle_reach", 0.03, 0.05)
    a, b = s.uniform("handle_thickness", 0.005, 0.008), s.uniform("handle_width", 0.006, 0.01)
    style = s.choice("handle_style", ["round", "square", "ear"])
    exponent = {"round": 2.0, "square": 3.0, "ear": 2.2}[style]
    skew = 0.25 if style == "ear" else 0.0
    handle = loop_handle(r_at(zt), zt, r_at(zb), zb, r_at(zt) - 0.01, r_at(zb) - 0.01,
                         reach, exponent, skew, a, b)
    parts.append(handle.transform(np.diag([-1.0, 1.0, 1.0])))
    return Assembly(parts)


def lotion_pump(s: Sampler) -> Assembly:
    """Pump bottle: round or oval body, screw collar (neck), stem and actuator (pump),
    nozzle towards +x."""
    Hb = s.uniform("body_height", 0.11, 0.18)
    R = s.uniform("radius", 0.025, 0.038)
    oval = s.uniform("oval", 0.6, 0.9) if s.flag("oval_body", 0.4) else 1.0
    shoulder = s.uniform("shoulder", 0.012, 0.03)
    rc, ch = s.uniform("collar_radius", 0.013, 0.016), s.uniform("collar_height", 0.012, 0.02)
    rs, sl = s.uniform("stem_radius", 0.0035, 0.005), s.uniform("stem_length", 0.008, 0.025)
    rh, hh = s.uniform("head_radius", 0.011, 0.016), s.uniform("head_height", 0.012, 0.02)
    nl, nr = s.uniform("nozzle_length", 0.02, 0.04), s.uniform("nozzle_radius", 0.003, 0.0045)
    droop = s.uniform("nozzle_droop", 0.0, 0.008)
    rn = 0.8 * rc
    prof = _bottle_body(Hb, R, rn, shoulder, Hb + 0.004, neck_label="body",
                        shoulder_exp=s.uniform("shoulder_shape", 1.8, 3.0))
    parts = [lathe(prof, sections=48, scale=(1.0, oval))]
    c = Profile(0.0, Hb - 0.002).to(rc, Hb - 0.002, "neck").to(rc, Hb + ch - 0.0015, "neck")
    c.arc(rc - 0.0015, Hb + ch - 0.0015, 0.0015, 0.0, PI / 2, "neck", n=3).to(0.0, Hb + ch, "neck")
    ribs = s.uniform("collar_ribs", 0.0, 0.04)
    parts.append(lathe(c, sections=48, modulate=lambda th, h: 1 + ribs * np.cos(20 * th)))
    z_stem = Hb + ch
    parts.append(cylinder(rs, (0, 0, z_stem - 0.003), (0, 0, z_stem + sl + 0.003), label="pump", sections=20))
    z_h = z_stem + sl
    fr = min(0.004, hh / 3)
    head = Profile(0.0, z_h).to(rh, z_h, "pump").to(rh, z_h + hh - fr, "pump")
    head.arc(rh - fr, z_h + hh - fr, fr, 0.0, PI / 2, "pump", n=4).to(0.0, z_h + hh, "pump")
    parts.append(lathe(head, sections=40))
    zn = z_h + 0.55 * hh
    path = bezier([(rh - 0.004, 0, zn), (rh + 0.6 * nl, 0, zn), (rh + nl, 0, zn - droop)], 12)
    parts.append(sweep(path, min(nr, 0.4 * hh), label="nozzle", sides=14, binormal=(0, 1, 0)))
    return Assembly(parts)


def trigger_sprayer(s: Sampler) -> Assembly:
    """Trigger spray bottle: oval body, collar (neck), sprayer head with nozzle (+x) and a
    trigger hanging under the head's front."""
    Hb = s.uniform("body_height", 0.14, 0.21)
    R = s.uniform("radius", 0.038, 0.052)
    oval = s.uniform("oval", 0.55, 0.85)
    waist = s.uniform("waist", 0.0, 0.006)
    shoulder = s.uniform("shoulder", 0.025, 0.045)
    rn = s.uniform("neck_radius", 0.012, 0.0145)
    neck = s.uniform("neck_length", 0.008, 0.015)
    rc, ch = s.uniform("collar_radius", 0.015, 0.018), s.uniform("collar_height", 0.014, 0.02)
    top = Hb + neck
    prof = _bottle_body(Hb, R, rn, shoulder, top + 0.003, waist=waist, neck_label="body",
                        shoulder_exp=s.uniform("shoulder_shape", 1.6, 2.6))
    parts = [lathe(prof, sections=48, scale=(1.0, oval))]
    c = Profile(0.0, top).to(rc, top, "neck").to(rc, top + ch, "neck").to(0.0, top + ch, "neck")
    ribs = s.uniform("collar_ribs", 0.0, 0.05)
    parts.append(lathe(c, sections=48, modulate=lambda th, h: 1 + ribs * np.cos(16 * th)))
    # head: hull of a tall rear block and a lower front block
    L = s.uniform("head_length", 0.065, 0.09)
    hh = s.uniform("head_height", 0.034, 0.05)
    hw = s.uniform("head_width", 0.026, 0.036)
    z0 = top + ch - 0.003
    x_rear = -rc - s.uniform("head_back", 0.002, 0.01)
    x_front = x_rear + L
    rear = blob((0.012, hw / 2, hh / 2), label="head", exponents=(0.4, 0.4),
                center=(x_rear + 0.012, 0, z0 + hh / 2))
    fh = hh * s.uniform("front_height", 0.55, 0.8)
    front = blob((0.008, hw * 0.42, fh / 2), label="head", exponents=(0.5, 0.5),
                 center=(x_front - 0.008, 0, z0 + hh - fh / 2))
    parts.append(hull(np.concatenate([rear.vertices, front.vertices]), label="head"))
    nz = z0 + hh - fh / 2
    nl, nrad = s.uniform("nozzle_length", 0.006, 0.014), s.uniform("nozzle_radius", 0.0045, 0.007)
    nrad = min(nrad, 0.45 * fh)
    parts.append(lathe(Profile(0.0, -0.004).to(nrad, -0.004, "nozzle").to(nrad, nl, "nozzle")
                       .to(0.0, nl, "nozzle"), sections=6 if s.flag("hex_nozzle", 0.5) else 24,
                       axis="x").translate((x_front - 0.002, 0, nz)))
    # trigger: curved plate under the head front, clear of the collar and the shoulder
    Lt = s.uniform("trigger_length", 0.03, 0.05)
    ta, tb = s.uniform("trigger_thickness", 0.0025, 0.0035), s.uniform("trigger_width", 0.007, 0.01)
    xt = max(x_front - s.uniform("trigger_inset", 0.012, 0.02), rc + ta + 0.004)
    # the hull's underside runs from the rear block's bottom to the front block's bottom
    xr, xf = x_rear + 0.012, x_front - 0.008
    z_under = z0 + (hh - fh) * np.clip((xt - xr) / (xf - xr), 0.0, 1.0)
    zt0 = z_under + 0.005
    shoulder_h = _surface_height(prof.arrays()[0], xt - 0.012)
    Lt = s.record("trigger_length_used", min(Lt, zt0 - shoulder_h - 0.006))
    path = bezier([(xt, 0, zt0), (xt + 0.012, 0, zt0 - Lt / 3), (xt + 0.006, 0, zt0 - 2 * Lt / 3),
                   (xt - 0.002, 0, zt0 - Lt)], 16)
    parts.append(sweep(path, ta, tb, label="trigger", sides=16, exponent=3.0, binormal=(0, 1, 0),
                       round_ends=(False, True)))
    return Assembly(parts)


def frying_pan(s: Sampler) -> Assembly:
    """Frying pan: flared wall, rounded rim, long handle on +x rising at an angle; the handle
    leaves the wall along the wall's normal. Optional hanging hole."""
    R = s.uniform("radius", 0.1, 0.14)
    depth = s.uniform("depth", 0.03, 0.055)
    flare = s.uniform("flare", 0.012, 0.03)
    t = s.uniform("wall", 0.003, 0.005)
    f = s.uniform("bottom_fillet", 0.006, 0.014)
    Rb = R - flare
    top = depth - t / 2
    # outer wall: the bottom rounded into the straight flared wall (quadratic Bézier fillet)
    wall_dir = np.array([flare, top]) / np.hypot(flare, top)
    q = np.array([Rb, 0.0]) + wall_dir * f
    fillet = bezier([(Rb - f, 0.0), (Rb, 0.0), q], 8)
    line = q + (np.array([R, top]) - q) * np.linspace(0.0, 1.0, 10)[1:, None]
    outer = np.concatenate([[(0.0, 0.0)], fillet, line])
    # inner wall: offset inwards by t along the outer normals
    d = np.gradient(outer[1:], axis=0)
    nrm = np.stack([d[:, 1], -d[:, 0]], 1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    inner = outer[1:] - t * nrm
    p = Profile(0.0, 0.0)
    for r, h in outer[1:]:
        p.to(r, h, "base" if h < 0.004 else ("rim" if h > depth - 0.006 else "body"))
    p.round_to(*inner[-1], "rim", n=6)
    for r, h in inner[::-1]:
        p.to(r, max(h, t), "rim" if h > depth - 0.006 else "interior")
    p.to(0.0, t, "interior")
    parts = [lathe(p, sections=64)]
    # handle
    za = depth * s.uniform("handle_height", 0.45, 0.65)
    i = int(np.argmin(np.abs(outer[1:, 1] - za)))
    (ro, ho), (nr_, nh) = outer[1:][i], nrm[i]
    start = np.array([ro - nr_ * t / 2, 0.0, ho - nh * t / 2])
    n3 = np.array([nr_, 0.0, nh])
    ang = np.radians(s.uniform("handle_angle_deg", 5.0, 20.0))
    L = s.uniform("handle_length", 0.15, 0.21)
    dirv = np.array([np.cos(ang), 0.0, np.sin(ang)])
    p3 = start + n3 * 0.015 + dirv * L
    path = bezier([start, start + n3 * 0.03, p3 - dirv * 0.6 * L, p3], 36)
    ha, hb = s.uniform("handle_half_height", 0.006, 0.009), s.uniform("handle_half_width", 0.009, 0.013)
    u = np.linspace(0.0, 1.0, len(path))
    handle = sweep(path, ha * (1 + 0.15 * u), hb * (1 + 0.25 * u), label="handle", sides=20,
                   exponent=s.uniform("handle_squareness", 2.0, 3.2), binormal=(0, 1, 0),
                   round_ends=(False, True))
    parts.append(handle)
    cutters = []
    if s.flag("hanging_hole", 0.5):
        c = p3 - dirv * 0.022
        hr = s.uniform("hole_radius", 0.004, 0.006)
        cutters.append(cylinder(hr, c - (0, 0, 0.05), c + (0, 0, 0.05), label="handle", sections=20))
    return Assembly(parts, cutters)
