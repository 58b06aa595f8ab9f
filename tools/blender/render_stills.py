"""Render overhead stills of one codewheel robot with Blender's Cycles path tracer.

An independent test set for codewheel: the scene is built here from the rig
file, the calibration and AprilTag's own tag image, and rendered by Cycles;
nothing of codewheel's own simulator or artwork is used.

What it renders
    The first robot of a codewheel rig file (`codewheel-rig/2`, JSON):
    - its tag: AprilTag's own 10 x 10 image of tag36h11 (the apriltag-imgs
      PNG of the rig's tag id, white ring included), nearest-neighbour
      sampled on a plane whose 8 x 8 black square is `tag_size` on a side,
      on slightly glossy paper (Principled BSDF, roughness 0.35) with a
      white paper margin beyond the ring. Tag frame as in codewheel's
      docs/design.md: origin at the tag centre, x to the printed right,
      y to the printed top, z out of the printed face;
    - each wheel: a cylinder about the rig's `axle` through its `center`,
      of its `radius` and `width`, its tread printed (matte paper) with the
      codebook's sequences by design.md's convention: code coordinate s
      (bits, [0, K)) is painted at body angle alpha = 2 pi s / K - theta,
      where the tread point at body angle alpha and axial offset x is
      c + x a + R (cos(alpha) u + sin(alpha) f), f = u x a; bit i covers
      s in [i, i+1), 1 white, 0 black; strip l of m covers
      x in [-w/2 + l w/m, -w/2 + (l+1) w/m] and carries sequence l. The
      wheel object is the unturned wheel rotated by theta (right-hand) about
      the axle, so the code at the reading point `up` is theta K / (2 pi);
    - a dark grey body box under the tag, between the wheels (the rig's
      `body` when it gives one);
    - a floor (mid-grey procedural noise, matte), a sun with a soft angle
      and a uniform world light.
    The robot stands on the floor (its lowest wheel touching z = 0 of the
    world), at a random place in view, a random yaw, tilted by independent
    uniform angles in [-T, T] about the world x and y axes, with random
    wheel angles.

    The camera is a pinhole from a ROS camera_info YAML calibration (zero
    distortion only), looking straight down from --camera-height metres
    above the world origin. fx -> lens (sensor fit horizontal), fx = fy
    (square pixels), the principal point -> shift_x / shift_y with OpenCV's
    pixel centres (pixel (0,0)'s centre at (0,0): cx = (W-1)/2 is no shift).
    Colour: 'Standard' view transform (no Filmic/AgX), sRGB display, saved
    as 16-bit RGB, turned into 8-bit grey here (all materials are neutral),
    optional seeded Gaussian sensor noise added in 8-bit grey levels, and
    written as PNG at compression level 9. Cycles on the CPU, fixed sample
    count, no adaptive sampling, no denoising (the noise is the path
    tracer's), Cycles' seed fixed per frame: a seed gives the same frames.

How to run it (from the repository's root)
    With Blender's Python module (`pip install bpy` in a Python it supports,
    plus numpy and Pillow):

        python tools/blender/render_stills.py --out DIR [options]

    or with a Blender executable (its Python needs Pillow):

        blender -b -P tools/blender/render_stills.py -- --out DIR [options]

    Options: --rig, --calib, --tag-images, --count, --seed, --tilt-deg,
    --noise-sigma, --samples, --camera-height, --dof-fstop; see --help.

What it writes (into --out)
    frame_000000.png, frame_000001.png, ...: 8-bit grey PNGs;
    truth.jsonl: one line a frame in codewheel's truth schema
    (docs/design.md, "Readings"): "frame", "time_s" (frame / --fps) and the
    robot with "rvec"/"tvec" (CameraFromTag, X_cam = R(rvec) X_tag + tvec,
    OpenCV camera frame: x right, y down, z forward, metres), its
    "tag_corners_px" (printed top-left, top-right, bottom-right,
    bottom-left, pixel (0,0) the centre of the top-left pixel) and its
    wheels ("status": "ok", "angle_rad" = theta - zero_offset in [0, 2 pi)),
    so that `codewheel read 'DIR/frame_*.png' --truth DIR/truth.jsonl`
    scores against it.
"""

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time

import numpy as np

import bpy
from PIL import Image

REPO = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))


# ----------------------------------------------------------------------------- inputs


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser(
        prog="render_stills.py",
        description="Cycles stills of a codewheel robot with their truth (see the module docstring).",
    )
    p.add_argument("--out", required=True, help="output folder (frame_NNNNNN.png, truth.jsonl)")
    p.add_argument("--rig", default=os.path.join(REPO, "fixtures/demo/rig.json"),
                   help="codewheel-rig/2 JSON file; its first robot is rendered")
    p.add_argument("--calib", default=os.path.join(REPO, "fixtures/blender/calib.yaml"),
                   help="ROS camera_info YAML (zero distortion)")
    p.add_argument("--tag-images", default=os.path.join(REPO, "fixtures/apriltag-imgs"),
                   help="folder of AprilTag's tag36h11 images (tag36_11_NNNNN.png)")
    p.add_argument("--count", type=int, default=3, help="number of frames")
    p.add_argument("--seed", type=int, default=1, help="seed of the poses, wheel angles, Cycles and noise")
    p.add_argument("--tilt-deg", type=float, default=4.0,
                   help="T: tilt uniform in [-T, T] about world x and, independently, about world y")
    p.add_argument("--noise-sigma", type=float, default=0.0,
                   help="Gaussian sensor noise added after rendering, in 8-bit grey levels (e.g. 4)")
    p.add_argument("--samples", type=int, default=64, help="Cycles samples per pixel")
    p.add_argument("--camera-height", type=float, default=0.8, help="camera above the floor (m)")
    p.add_argument("--margin-px", type=float, default=30.0,
                   help="the tag, its paper and the wheels stay this far inside the image")
    p.add_argument("--dof-fstop", type=float, default=0.0,
                   help="depth of field with this f-number, focused on the tag (0: off, the default)")
    p.add_argument("--sun-strength", type=float, default=2.2, help="sun irradiance (W/m^2)")
    p.add_argument("--sun-angle-deg", type=float, default=8.0, help="sun's angular diameter (soft shadows)")
    p.add_argument("--world-strength", type=float, default=0.25, help="uniform world light")
    p.add_argument("--fps", type=float, default=30.0, help="time_s = frame / fps in the truth")
    p.add_argument("--threads", type=int, default=0, help="Cycles threads (0: all cores)")
    return p.parse_args(argv)


def read_calib(path):
    """The ROS camera_info YAML fields this needs, without a YAML library."""
    text = open(path).read()

    def scalar(key):
        m = re.search(r"^%s:\s*([^\s#]+)" % key, text, re.M)
        if not m:
            raise SystemExit(f"{path}: no {key}")
        return m.group(1)

    def data(key):
        m = re.search(r"^%s:\s*\n(?:\s+\w+:.*\n)*?\s+data:\s*\[([^\]]*)\]" % key, text, re.M)
        if not m:
            raise SystemExit(f"{path}: no {key}.data")
        return [float(v) for v in m.group(1).split(",")]

    w, h = int(scalar("image_width")), int(scalar("image_height"))
    k = np.array(data("camera_matrix")).reshape(3, 3)
    dist = data("distortion_coefficients")
    if any(abs(d) > 0 for d in dist):
        raise SystemExit(f"{path}: distortion {dist}: a Blender pinhole renders none; give zeros")
    if abs(k[0, 1]) > 0 or list(k[2]) != [0.0, 0.0, 1.0]:
        raise SystemExit(f"{path}: skew or a bad last row")
    if abs(k[0, 0] - k[1, 1]) > 1e-9 * k[0, 0]:
        raise SystemExit(f"{path}: fx != fy (this script renders square pixels)")
    return w, h, k


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def read_rig(path):
    rig = json.load(open(path))
    if rig.get("format") != "codewheel-rig/2" or rig.get("tag_family") != "tag36h11":
        raise SystemExit(f"{path}: not a codewheel-rig/2 tag36h11 rig")
    robot = rig["robots"][0]
    wheels = []
    for wh in robot["wheels"]:
        cb_path = os.path.join(os.path.dirname(os.path.abspath(path)), wh["codebook"])
        cb = json.load(open(cb_path))
        if cb.get("alphabet_size") != 2:
            raise SystemExit(f"{cb_path}: only binary codebooks are drawn")
        seqs = cb["sequences"]
        a, u = unit(wh["axle"]), unit(wh["up"])
        if abs(a @ u) > 1e-6:
            raise SystemExit(f"{path}: wheel {wh['name']}: up not perpendicular to axle")
        wheels.append(dict(
            name=wh["name"], c=np.array(wh["center"], float), a=a, u=u, f=np.cross(u, a),
            R=float(wh["radius"]), w=float(wh["width"]), seqs=seqs, K=len(seqs[0]),
            zero=float(wh.get("zero_offset", 0.0)),
        ))
    return robot, wheels


# ----------------------------------------------------------------------------- geometry


def rot_x(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_axis(a, t):
    """Right-hand rotation by t about the unit axis a (Rodrigues)."""
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k


def rodrigues_vec(r):
    """The rotation vector of a rotation matrix (OpenCV's Rodrigues)."""
    cos = max(-1.0, min(1.0, (np.trace(r) - 1) / 2))
    th = math.acos(cos)
    if th < 1e-12:
        return np.zeros(3)
    if th > math.pi - 1e-6:
        # near pi: the axis from the symmetric part
        m = (r + np.eye(3)) / 2
        i = int(np.argmax(np.diag(m)))
        ax = m[:, i] / math.sqrt(m[i, i])
        return ax * th
    ax = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2 * math.sin(th))
    return ax * th


def mat4(r, t):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = t
    return m


class Camera:
    """OpenCV pinhole at `centre` in the world, looking straight down: camera x = world +x,
    camera y (down in the image) = world -y, camera z (forward) = world -z."""

    def __init__(self, w, h, k, height):
        self.w, self.h, self.k = w, h, k
        self.centre = np.array([0.0, 0.0, height])
        self.r_cw = np.diag([1.0, -1.0, -1.0])  # camera-from-world rotation

    def to_cam(self, pw):
        return (self.r_cw @ (np.asarray(pw, float) - self.centre).T).T

    def project(self, pw):
        pc = self.to_cam(np.atleast_2d(pw))
        uv = (self.k @ pc.T).T
        return uv[:, :2] / uv[:, 2:3], pc[:, 2]


# ----------------------------------------------------------------------------- scene


def clear_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def new_material(name):
    m = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        m.use_nodes = True
    nt = m.node_tree
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    return m, nt, bsdf


def paper_image_material(name, img, lo, hi, roughness, extend):
    """Principled paper whose albedo is lo where the image is 0 and hi where it is 1,
    the image sampled nearest-neighbour (Closest) at the object's UVs."""
    m, nt, bsdf = new_material(name)
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = "Closest"
    tex.extension = "EXTEND" if extend else "REPEAT"
    uv = nt.nodes.new("ShaderNodeUVMap")
    nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.inputs["To Min"].default_value = lo
    rng.inputs["To Max"].default_value = hi
    nt.links.new(tex.outputs["Color"], rng.inputs["Value"])
    nt.links.new(rng.outputs["Result"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    return m


def plain_material(name, grey, roughness):
    m, nt, bsdf = new_material(name)
    bsdf.inputs["Base Color"].default_value = (grey, grey, grey, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    return m


def floor_material():
    m, nt, bsdf = new_material("floor")
    coord = nt.nodes.new("ShaderNodeTexCoord")
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 40.0
    noise.inputs["Detail"].default_value = 4.0
    noise.inputs["Roughness"].default_value = 0.6
    nt.links.new(coord.outputs["Object"], noise.inputs["Vector"])
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.inputs["From Min"].default_value = 0.3
    rng.inputs["From Max"].default_value = 0.7
    rng.inputs["To Min"].default_value = 0.10
    rng.inputs["To Max"].default_value = 0.30
    nt.links.new(noise.outputs["Fac"], rng.inputs["Value"])
    nt.links.new(rng.outputs["Result"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 1.0
    return m


def mesh_object(name, verts, faces, uvs=None, smooth=False, material=None):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    if uvs is not None:
        layer = me.uv_layers.new(name="UVMap")
        flat = []
        for f, fuv in zip(faces, uvs):
            flat.extend(fuv)
        layer.data.foreach_set("uv", np.array(flat, float).ravel())
    for poly in me.polygons:
        poly.use_smooth = smooth
    me.validate()
    me.update()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    if material is not None:
        ob.data.materials.append(material)
    return ob


def tag_image(path):
    img = bpy.data.images.load(path)
    if tuple(img.size) != (10, 10):
        raise SystemExit(f"{path}: {tuple(img.size)}, not AprilTag's 10 x 10 tag36h11 image")
    img.colorspace_settings.name = "Non-Color"
    return img


def tread_image(name, seqs):
    """K x m pixels: column i = bit i, row l (from the bottom, Blender's order) = sequence l."""
    k, m = len(seqs[0]), len(seqs)
    img = bpy.data.images.new(name, k, m, alpha=False)
    img.colorspace_settings.name = "Non-Color"  # before the pixels: a change regenerates them
    px = np.ones((m, k, 4), np.float32)
    for l, seq in enumerate(seqs):
        px[l, :, :3] = np.array([float(ch) for ch in seq], np.float32)[:, None]
    img.pixels.foreach_set(px.ravel())
    img.update()
    img.pack()
    back = np.empty(px.size, np.float32)
    img.pixels.foreach_get(back)
    if not np.array_equal(back.reshape(px.shape), px):
        raise SystemExit(f"{name}: the tread image did not keep its pixels")
    return img


def build_tag(s, mat_tag):
    """The tag's paper in the tag frame, z = 0: the 10 x 10 image spans 10 s / 8 (row 0 at +y,
    column 0 at -x), the paper margin beyond it white (the image's ring, extended)."""
    half_img = 10 * s / 16
    half_paper = half_img + 0.004
    corners = [(-half_paper, -half_paper), (half_paper, -half_paper),
               (half_paper, half_paper), (-half_paper, half_paper)]
    verts = [(x, y, 0.0) for x, y in corners]
    uvs = [[((x + half_img) / (2 * half_img), (y + half_img) / (2 * half_img)) for x, y in corners]]
    return mesh_object("tag", verts, [(0, 1, 2, 3)], uvs, material=mat_tag), half_paper


def build_wheel(wh, mat_tread, mat_side, segments):
    """The unturned wheel in a frame at its centre with the tag's axes: tread vertices at
    x a + R (cos(alpha) u + sin(alpha) f), UV (s / K, (x + w/2) / w) with s = K alpha / (2 pi)."""
    a, u, f, r, w = wh["a"], wh["u"], wh["f"], wh["R"], wh["w"]
    verts, faces, uvs = [], [], []
    for i in range(segments + 1):
        al = 2 * math.pi * i / segments
        d = r * (math.cos(al) * u + math.sin(al) * f)
        verts.append(-w / 2 * a + d)
        verts.append(+w / 2 * a + d)
    for i in range(segments):
        v0, v1, v2, v3 = 2 * i, 2 * i + 1, 2 * i + 3, 2 * i + 2
        faces.append((v0, v1, v2, v3))
        s0, s1 = i / segments, (i + 1) / segments
        uvs.append([(s0, 0.0), (s0, 1.0), (s1, 1.0), (s1, 0.0)])
    # outward normals: check the first face
    p = [np.asarray(verts[j]) for j in faces[0]]
    n = np.cross(p[1] - p[0], p[3] - p[0])
    mid = sum(p) / 4
    if n @ (mid - (mid @ a) * a) < 0:
        faces = [tuple(reversed(fc)) for fc in faces]
        uvs = [list(reversed(fu)) for fu in uvs]
    tread = mesh_object(wh["name"] + "-tread", verts, faces, uvs, smooth=True, material=mat_tread)
    # side walls (hub): two fans
    sv, sf = [], []
    for side in (-1, 1):
        base = len(sv)
        sv.append(side * w / 2 * a)
        for i in range(segments):
            al = 2 * math.pi * i / segments
            sv.append(side * w / 2 * a + r * (math.cos(al) * u + math.sin(al) * f))
        for i in range(segments):
            tri = (base, base + 1 + i, base + 1 + (i + 1) % segments)
            sf.append(tri if side < 0 else tuple(reversed(tri)))
    sides = mesh_object(wh["name"] + "-sides", sv, sf, material=mat_side)
    return tread, sides


def box_object(name, lo, hi, material):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    f = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return mesh_object(name, v, f, material=material)


def set_world_matrix(ob, m):
    from mathutils import Matrix
    ob.matrix_world = Matrix([list(row) for row in m])


def setup_render(args, w, h, k):
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    cy = sc.cycles
    cy.device = "CPU"
    cy.samples = args.samples
    cy.use_adaptive_sampling = False
    cy.use_denoising = False
    # a flat, opaque, matte scene: two diffuse and two glossy bounces carry nearly all its light
    cy.max_bounces = 4
    cy.diffuse_bounces = 2
    cy.glossy_bounces = 2
    cy.transmission_bounces = 0
    cy.volume_bounces = 0
    cy.transparent_max_bounces = 0
    cy.use_light_tree = False
    cy.caustics_reflective = False
    cy.caustics_refractive = False
    if args.threads > 0:
        sc.render.threads_mode = "FIXED"
        sc.render.threads = args.threads
    sc.render.resolution_x, sc.render.resolution_y = w, h
    sc.render.resolution_percentage = 100
    sc.render.pixel_aspect_x = sc.render.pixel_aspect_y = 1.0
    sc.render.film_transparent = False
    sc.render.dither_intensity = 0.0
    sc.render.use_compositing = False
    sc.render.use_sequencer = False
    sc.display_settings.display_device = "sRGB"
    sc.view_settings.view_transform = "Standard"
    sc.view_settings.look = "None"
    sc.view_settings.exposure = 0.0
    sc.view_settings.gamma = 1.0
    sc.view_settings.use_curve_mapping = False
    im = sc.render.image_settings
    im.file_format = "PNG"
    im.color_mode = "BW"  # every material and light is neutral: R = G = B
    im.color_depth = "16"
    im.compression = 0

    cam_data = bpy.data.cameras.new("camera")
    cam_data.type = "PERSP"
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = 36.0
    cam_data.lens = k[0, 0] * cam_data.sensor_width / w
    # Blender's image centre is OpenCV's ((W-1)/2, (H-1)/2); shifts are fractions of max(W, H);
    # Blender's shift_y is up, OpenCV's v down.
    cam_data.shift_x = ((w - 1) / 2 - k[0, 2]) / max(w, h)
    cam_data.shift_y = (k[1, 2] - (h - 1) / 2) / max(w, h)
    cam_data.clip_start = 0.01
    cam_data.clip_end = 10.0
    cam_data.dof.use_dof = args.dof_fstop > 0
    if args.dof_fstop > 0:
        cam_data.dof.aperture_fstop = args.dof_fstop
    cam = bpy.data.objects.new("camera", cam_data)
    sc.collection.objects.link(cam)
    # Blender's camera looks along its -z with +y up in the image: at identity rotation
    # it looks down the world's -z, image right = world +x, image up = world +y.
    set_world_matrix(cam, mat4(np.eye(3), [0.0, 0.0, args.camera_height]))
    sc.camera = cam
    return cam_data


def setup_lights(args):
    sc = bpy.context.scene
    world = bpy.data.worlds.new("world")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bg.inputs["Strength"].default_value = args.world_strength
    sc.world = world
    sun_data = bpy.data.lights.new("sun", "SUN")
    sun_data.energy = args.sun_strength
    sun_data.angle = math.radians(args.sun_angle_deg)
    sun = bpy.data.objects.new("sun", sun_data)
    sc.collection.objects.link(sun)
    # light from 40 degrees off the zenith, from the world's +x +y side
    set_world_matrix(sun, mat4(rot_z(math.radians(135)) @ rot_x(math.radians(40)), [0, 0, 2]))


# ----------------------------------------------------------------------------- frames


def robot_pose(rng, cam, wheels, tilt, probe_tag, margin):
    """World-from-tag rotation and translation: yaw, then tilts about world x and y, then
    placed so the lowest wheel touches z = 0 at a random spot where every probe point
    projects at least `margin` pixels inside the image."""
    yaw = rng.uniform(0, 2 * math.pi)
    tx, ty = rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt)
    r = rot_x(tx) @ rot_y(ty) @ rot_z(yaw)
    lift = max(
        wh["R"] * math.sqrt(max(0.0, 1 - (r @ wh["a"])[2] ** 2))
        + wh["w"] / 2 * abs((r @ wh["a"])[2]) - (r @ wh["c"])[2]
        for wh in wheels)
    probes = list(probe_tag)
    for wh in wheels:
        for al in np.linspace(0, 2 * math.pi, 36, endpoint=False):
            for x in (-wh["w"] / 2, wh["w"] / 2):
                probes.append(wh["c"] + x * wh["a"] + wh["R"] * (math.cos(al) * wh["u"] + math.sin(al) * wh["f"]))
    probes = np.array(probes)
    reach = cam.centre[2] * max(cam.w, cam.h) / cam.k[0, 0]
    for _ in range(10000):
        t = np.array([rng.uniform(-reach, reach), rng.uniform(-reach, reach), lift])
        uv, z = cam.project((r @ probes.T).T + t)
        if (z > 0).all() and (uv[:, 0] >= margin).all() and (uv[:, 0] <= cam.w - 1 - margin).all() \
                and (uv[:, 1] >= margin).all() and (uv[:, 1] <= cam.h - 1 - margin).all():
            return r, t, (yaw, tx, ty)
    raise SystemExit("no place in view keeps the robot inside the margin: lower --margin-px or raise the camera")


def to_grey8(path16, sigma, rng):
    im = Image.open(path16)
    if im.mode not in ("I;16", "I;16B", "I"):
        raise SystemExit(f"{path16}: {im.mode}, not a 16-bit grey render")
    a = np.asarray(im).astype(np.float64) * (255.0 / 65535.0)
    if sigma > 0:
        a = a + rng.normal(0.0, sigma, a.shape)
    return np.clip(np.rint(a), 0, 255).astype(np.uint8)


def main():
    args = parse_args()
    w, h, k = read_calib(args.calib)
    robot, wheels = read_rig(args.rig)
    s = float(robot["tag_size"])
    tag_path = os.path.join(args.tag_images, "tag36_11_%05d.png" % int(robot["tag_id"]))
    os.makedirs(args.out, exist_ok=True)

    clear_scene()
    setup_render(args, w, h, k)
    setup_lights(args)
    cam = Camera(w, h, k, args.camera_height)

    mat_tag = paper_image_material("tag-paper", tag_image(tag_path), 0.04, 0.80, 0.35, extend=True)
    tag, half_paper = build_tag(s, mat_tag)
    mat_side = plain_material("wheel-side", 0.05, 0.6)
    wheel_obs = []
    for wh in wheels:
        mat = paper_image_material(wh["name"] + "-tread", tread_image(wh["name"] + "-code", wh["seqs"]),
                                   0.04, 0.80, 0.9, extend=False)
        wheel_obs.append(build_wheel(wh, mat, mat_side, segments=wh["K"] * 6))
    # body: the rig's box, or one under the tag's paper, 3 mm short of the wheels' inner faces
    if "body" in robot:
        lo, hi = np.array(robot["body"]["min"], float), np.array(robot["body"]["max"], float)
    else:
        inner = min(abs(wh["c"][1]) - wh["w"] / 2 for wh in wheels)
        bottom = max(wh["c"][2] - wh["R"] for wh in wheels) + 0.012
        half_y = min(inner - 0.003, half_paper + 0.01)
        lo = np.array([-(half_paper + 0.01), -half_y, bottom])
        hi = np.array([half_paper + 0.01, half_y, -0.0005])
    body = box_object("body", lo, hi, plain_material("body", 0.06, 0.5))
    floor = mesh_object("floor", [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], [(0, 1, 2, 3)],
                        material=floor_material())

    corners_tag = np.array([[-s / 2, s / 2, 0], [s / 2, s / 2, 0], [s / 2, -s / 2, 0], [-s / 2, -s / 2, 0]])
    probe_tag = [np.array([x, y, 0.0]) for x in (-half_paper, half_paper) for y in (-half_paper, half_paper)]
    probe_tag += [np.array([x, y, z]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    rng = np.random.default_rng(args.seed)
    tmp = tempfile.mkdtemp(prefix="render_stills_")
    sc = bpy.context.scene
    lines, times = [], []
    print(f"Blender {bpy.app.version_string}, Cycles {args.samples} spp, {w}x{h}, fx {k[0, 0]}, "
          f"lens {sc.camera.data.lens:.4f} mm, shift ({sc.camera.data.shift_x}, {sc.camera.data.shift_y})",
          flush=True)
    try:
        for fi in range(args.count):
            r_wt, t_wt, (yaw, tx, ty) = robot_pose(rng, cam, wheels, math.radians(args.tilt_deg),
                                                   probe_tag, args.margin_px)
            thetas = [rng.uniform(0, 2 * math.pi) for _ in wheels]
            m_wt = mat4(r_wt, t_wt)
            for ob in (tag, body):
                set_world_matrix(ob, m_wt)
            for wh, (tread, sides), th in zip(wheels, wheel_obs, thetas):
                m = m_wt @ mat4(rot_axis(wh["a"], th), wh["c"])
                set_world_matrix(tread, m)
                set_world_matrix(sides, m)
            body_low = min((r_wt @ np.array([x, y, lo[2]]) + t_wt)[2] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]))
            if body_low <= 0:
                raise SystemExit(f"frame {fi}: the body reaches the floor ({body_low:.4f} m)")
            if args.dof_fstop > 0:
                sc.camera.data.dof.focus_distance = float(cam.to_cam(t_wt)[2])
            sc.cycles.seed = (args.seed * 100003 + fi) % (2 ** 31)
            sc.frame_set(1)
            path16 = os.path.join(tmp, "render.png")
            sc.render.filepath = path16
            t0 = time.time()
            bpy.ops.render.render(write_still=True)
            dt = time.time() - t0
            times.append(dt)
            grey = to_grey8(path16, args.noise_sigma, np.random.default_rng([args.seed, fi, 7]))
            name = "frame_%06d.png" % fi
            Image.fromarray(grey, mode="L").save(os.path.join(args.out, name), compress_level=9)

            r_ct = cam.r_cw @ r_wt
            t_ct = cam.r_cw @ (t_wt - cam.centre)
            corners_px, _ = cam.project((r_wt @ corners_tag.T).T + t_wt)
            wl = []
            for wh, th in zip(wheels, thetas):
                ang = (th - wh["zero"]) % (2 * math.pi)
                wl.append({"name": wh["name"], "status": "ok", "angle_rad": ang,
                           "angle_deg": math.degrees(ang), "confidence": 1.0})
            lines.append(json.dumps({
                "frame": fi, "time_s": fi / args.fps,
                "robots": [{"name": robot["name"], "tag_id": int(robot["tag_id"]),
                            "rvec": rodrigues_vec(r_ct).tolist(), "tvec": t_ct.tolist(),
                            "reprojection_error_px": 0.0,
                            "tag_corners_px": corners_px.tolist(), "wheels": wl}]}))
            print(f"{name}: {dt:.1f} s  yaw {math.degrees(yaw):6.1f}  tilt x {math.degrees(tx):5.2f} "
                  f"y {math.degrees(ty):5.2f} deg  tag at ({t_wt[0]:+.3f}, {t_wt[1]:+.3f}, {t_wt[2]:.4f}) m  "
                  f"wheels {' '.join('%.4f' % t for t in thetas)} rad", flush=True)
        with open(os.path.join(args.out, "truth.jsonl"), "w") as fh:
            fh.write("\n".join(lines) + "\n")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if times:
        print(f"rendered {len(times)} frames: {np.mean(times):.1f} s a frame (median {np.median(times):.1f}, "
              f"max {np.max(times):.1f})", flush=True)


if __name__ == "__main__":
    main()
