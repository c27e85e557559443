"""Offscreen rasterizer (moderngl on EGL, CPU llvmpipe or a GPU) for synthetic frames: RGB, metric depth and
per-mesh id masks, with the projection built exactly from the OpenCV intrinsics K.

The fragment shader writes the camera-frame z of the surface (perspective-correct interpolation, float32) into a
float texture, so a depth pixel (u, v, z) back-projects exactly onto the mesh: p_cam = z K^-1 [u, v, 1]^T, with
pixel (u, v) sampled at its centre. Background depth is 0 and background id is 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int, UInt8

from reisom_core.errors import ModelUnavailableError
from reisom_core.types import CameraIntrinsics

_VERTEX_SHADER = """
#version 330
uniform mat4 u_cam_local;
uniform mat4 u_proj;
in vec3 in_pos;
in vec3 in_color;
in vec3 in_normal;
out vec3 v_cam;
out vec3 v_local;
out vec3 v_color;
out vec3 v_normal;
void main() {
    vec4 p = u_cam_local * vec4(in_pos, 1.0);
    v_cam = p.xyz;
    v_normal = mat3(u_cam_local) * in_normal;
    v_local = in_pos;
    v_color = in_color;
    gl_Position = u_proj * vec4(p.xyz, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330
uniform int u_id;
uniform int u_pattern;
uniform vec3 u_light_cam;
uniform float u_ambient;
in vec3 v_cam;
in vec3 v_local;
in vec3 v_color;
in vec3 v_normal;
layout(location = 0) out vec4 out_color;
layout(location = 1) out float out_depth;
layout(location = 2) out int out_id;
float hash(vec2 p) { return fract(sin(dot(p, vec2(127.1, 311.7))) * 43758.5453); }
float vnoise(vec2 p) {
    vec2 i = floor(p); vec2 f = fract(p); f = f * f * (3.0 - 2.0 * f);
    return mix(mix(hash(i), hash(i + vec2(1, 0)), f.x), mix(hash(i + vec2(0, 1)), hash(i + vec2(1, 1)), f.x), f.y);
}
void main() {
    vec3 n = normalize(cross(dFdx(v_cam), dFdy(v_cam)));  // flat (per-face) normal
    if (dot(v_normal, v_normal) > 0.25) n = normalize(v_normal);  // a mesh with vertex normals: smooth shading
    if (dot(n, v_cam) > 0.0) n = -n;  // face the camera
    vec3 albedo = v_color;
    if (u_pattern == 1) {  // checker + grain (table)
        vec2 q = v_local.xy / 0.05;
        float c = mod(floor(q.x) + floor(q.y), 2.0);
        float g = 0.6 * vnoise(v_local.xy / 0.006) + 0.4 * vnoise(v_local.xy / 0.02);
        albedo *= mix(0.72, 1.0, c) * (0.8 + 0.35 * g);
    } else if (u_pattern == 2) {  // soft large-scale blotches (room walls and floor)
        vec3 p = v_local / 0.25;
        float g = 0.6 * vnoise(p.xy + 3.1 * p.z) + 0.4 * vnoise(p.yz * 2.3 + 1.7 * p.x);
        albedo *= 0.75 + 0.4 * g;
    }
    vec3 view = normalize(-v_cam);
    float head = max(dot(n, view), 0.0);
    float key = max(dot(n, -u_light_cam), 0.0);
    float shade = u_ambient + (1.0 - u_ambient) * (0.55 * head + 0.45 * key);
    vec3 col = albedo * shade;
    if (u_pattern == 3) {  // skin: wrapped diffuse (light bleeds past the terminator, reddened: subsurface
        // scattering), fine pore-scale grain, a broad weak sheen
        float g = vnoise(v_cam.xy / 0.0015 + 7.0 * v_cam.z);
        float wrap = max((dot(n, -u_light_cam) + 0.5) / 1.5, 0.0);
        float diff = u_ambient + (1.0 - u_ambient) * (0.5 * head + 0.5 * wrap);
        vec3 sss = vec3(1.0, 0.55, 0.45) * (1.0 - head) * 0.12;
        vec3 h = normalize(view - u_light_cam);
        float spec = 0.07 * pow(max(dot(n, h), 0.0), 12.0);
        col = albedo * (0.94 + 0.12 * g) * diff + albedo * sss + vec3(spec);
    }
    out_color = vec4(clamp(col, 0.0, 1.0), 1.0);
    out_depth = v_cam.z;
    out_id = u_id;
}
"""


@dataclass
class RenderOutput:
    """One rendered frame: RGB, metric depth along the optical axis (0 = background) and mesh ids (0 = none)."""

    rgb: UInt8[np.ndarray, "H W 3"]
    depth_m: Float[np.ndarray, "H W"]
    ids: Int[np.ndarray, "H W"]


def projection_from_K(intrinsics: CameraIntrinsics, near_m: float, far_m: float) -> Float[np.ndarray, "4 4"]:
    """Clip-space matrix of an OpenCV camera (x right, y down, z forward) such that pixel (u, v) of the returned
    image (row 0 at the top after the vertical flip done on read-back) is sampled at u = fx x/z + cx."""
    W, H = intrinsics.width, intrinsics.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * intrinsics.fx / W
    P[0, 2] = 2.0 * (intrinsics.cx + 0.5) / W - 1.0
    P[1, 1] = -2.0 * intrinsics.fy / H
    P[1, 2] = 1.0 - 2.0 * (intrinsics.cy + 0.5) / H
    P[2, 2] = (far_m + near_m) / (far_m - near_m)
    P[2, 3] = -2.0 * far_m * near_m / (far_m - near_m)
    P[3, 2] = 1.0
    return P


def create_context():
    """A standalone moderngl context on EGL; a clear ModelUnavailableError when EGL/Mesa is missing."""
    try:
        import moderngl
    except ImportError as exc:
        raise ModelUnavailableError("synthetic rendering needs moderngl (pip install moderngl==5.13.0)") from exc
    try:
        return moderngl.create_standalone_context(backend="egl")
    except Exception as exc:
        raise ModelUnavailableError(
            f"cannot create an EGL OpenGL context for offscreen rendering ({exc}); install Mesa's EGL/GL drivers: "
            "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri") from exc


class Renderer:
    """Renders named meshes (each with a pose T_world_local or vertices updated per frame) from a camera pose."""

    def __init__(self, intrinsics: CameraIntrinsics, near_m: float = 0.02, far_m: float = 20.0,
                 ambient: float = 0.35, light_dir_cam: tuple[float, float, float] = (0.3, 0.8, 0.5)):
        self.intrinsics = intrinsics
        self._ctx = create_context()
        ctx = self._ctx
        size = (intrinsics.width, intrinsics.height)
        self._color = ctx.texture(size, 4, dtype="f1")
        self._depth_tex = ctx.texture(size, 1, dtype="f4")
        self._id_tex = ctx.texture(size, 1, dtype="i4")
        self._zbuf = ctx.depth_renderbuffer(size)
        self._fbo = ctx.framebuffer([self._color, self._depth_tex, self._id_tex], self._zbuf)
        self._prog = ctx.program(vertex_shader=_VERTEX_SHADER, fragment_shader=_FRAGMENT_SHADER)
        self._prog["u_proj"].write(projection_from_K(intrinsics, near_m, far_m).T.astype("f4").tobytes())
        light = np.asarray(light_dir_cam, float)
        self._prog["u_light_cam"].value = tuple((light / np.linalg.norm(light)).tolist())
        self._prog["u_ambient"].value = float(ambient)
        self._meshes: dict[str, dict] = {}

    def set_mesh(self, name: str, vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"],
                 colors: Float[np.ndarray, "V 3"], mesh_id: int, pattern: int = 0,
                 normals: Float[np.ndarray, "V 3"] | None = None) -> None:
        """Upload (or replace) a mesh; ``vertices`` are in its local frame, ``mesh_id`` > 0 marks its pixels;
        with unit vertex ``normals`` it is shaded smoothly, else flat per face."""
        self.remove_mesh(name)
        ctx = self._ctx
        vbo = ctx.buffer(np.ascontiguousarray(vertices, dtype="f4").tobytes())
        cbo = ctx.buffer(np.ascontiguousarray(colors, dtype="f4").tobytes())
        nrm = np.zeros((len(vertices), 3)) if normals is None else normals
        nbo = ctx.buffer(np.ascontiguousarray(nrm, dtype="f4").tobytes())
        ibo = ctx.buffer(np.ascontiguousarray(faces, dtype="i4").tobytes())
        vao = ctx.vertex_array(self._prog, [(vbo, "3f", "in_pos"), (cbo, "3f", "in_color"), (nbo, "3f", "in_normal")],
                               index_buffer=ibo)
        self._meshes[name] = dict(vbo=vbo, cbo=cbo, nbo=nbo, ibo=ibo, vao=vao, id=int(mesh_id), pattern=int(pattern),
                                  nverts=len(vertices))

    def update_vertices(self, name: str, vertices: Float[np.ndarray, "V 3"],
                        normals: Float[np.ndarray, "V 3"] | None = None) -> None:
        mesh = self._meshes[name]
        if len(vertices) != mesh["nverts"]:
            raise ValueError(f"mesh {name!r}: {len(vertices)} vertices, uploaded {mesh['nverts']}")
        mesh["vbo"].write(np.ascontiguousarray(vertices, dtype="f4").tobytes())
        if normals is not None:
            mesh["nbo"].write(np.ascontiguousarray(normals, dtype="f4").tobytes())

    def remove_mesh(self, name: str) -> None:
        mesh = self._meshes.pop(name, None)
        if mesh is not None:
            for key in ("vao", "vbo", "cbo", "nbo", "ibo"):
                mesh[key].release()

    def render(self, T_world_cam: Float[np.ndarray, "4 4"], poses: dict[str, np.ndarray] | None = None,
               only: list[str] | None = None) -> RenderOutput:
        """Render the meshes (all, or those in ``only``); ``poses[name]`` = T_world_local (identity if absent)."""
        import moderngl

        poses = poses or {}
        T_cam_world = np.linalg.inv(np.asarray(T_world_cam, float))
        ctx = self._ctx
        self._fbo.use()
        self._fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        names = only if only is not None else list(self._meshes)
        for name in names:
            mesh = self._meshes[name]
            T_cam_local = T_cam_world @ np.asarray(poses.get(name, np.eye(4)), float)
            self._prog["u_cam_local"].write(T_cam_local.T.astype("f4").tobytes())
            self._prog["u_id"].value = mesh["id"]
            self._prog["u_pattern"].value = mesh["pattern"]
            mesh["vao"].render(moderngl.TRIANGLES)
        W, H = self.intrinsics.width, self.intrinsics.height
        rgb = np.frombuffer(self._fbo.read(components=3, attachment=0), dtype=np.uint8).reshape(H, W, 3)
        depth = np.frombuffer(self._fbo.read(components=1, attachment=1, dtype="f4"), dtype=np.float32).reshape(H, W)
        ids = np.frombuffer(self._fbo.read(components=1, attachment=2, dtype="i4"), dtype=np.int32).reshape(H, W)
        return RenderOutput(rgb=np.ascontiguousarray(rgb[::-1]), depth_m=np.ascontiguousarray(depth[::-1]),
                            ids=np.ascontiguousarray(ids[::-1]))

    def close(self) -> None:
        for name in list(self._meshes):
            self.remove_mesh(name)
        self._fbo.release()
        self._ctx.release()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
