"""Reproducer for the ``warp`` target (``wp.mesh_query_ray`` in a kernel; the calls of
:mod:`harness.targets.warp`, whose closest-hit and any-hit kernels the script holds as the
adapter defines them, :func:`harness.targets.warp.kernel_source`)."""

from __future__ import annotations

from harness.bugreport import Writer
from harness.targets.warp import kernel_source

__all__ = ["writer"]

_CODE = """\
wp.config.log_level = wp.LOG_WARNING
wp.init()
DEVICE = {device!r}


{kernel}

mesh = wp.Mesh(
    points=wp.array(V, dtype=wp.vec3, device=DEVICE),
    indices=wp.array(F.reshape(-1), dtype=wp.int32, device=DEVICE),
)
# Warp accepts t < max_t: max_t = the next float32 above tmax makes that t <= tmax.
max_t = np.nextafter(TMAX, np.float32(np.inf))
t_out = wp.empty(len(O), dtype=wp.float32, device=DEVICE)
face_out = wp.empty(len(O), dtype=wp.int32, device=DEVICE)
u_out = wp.empty(len(O), dtype=wp.float32, device=DEVICE)
v_out = wp.empty(len(O), dtype=wp.float32, device=DEVICE)
{launch}
face = [int(x) for x in face_out.numpy()]
t = [float(x) for x in t_out.numpy()]
VERSION = wp.config.version
"""

# wp.mesh_query_ray_anyhit with the same exclusive max_t as the closest-hit kernel above.
_OCCLUDED = """\


{kernel}

hit_out = wp.empty(len(OCC_O), dtype=wp.int32, device=DEVICE)
{launch}
occluded = [bool(x) for x in hit_out.numpy()]
"""


def _launch(kernel: str, origins: str, directions: str, max_t: str, outputs: str) -> str:
    """The script's launch of ``kernel`` over the rays ``origins``, ``directions`` with
    ``max_t`` (names or expressions of the script): the inputs the adapter passes
    (:meth:`harness.targets.warp.WarpIntersector._inputs`), to the arrays ``outputs``."""
    return f"""\
wp.launch(
    {kernel},
    dim=len({origins}),
    inputs=[
        mesh.id,
        wp.array({origins}, dtype=wp.vec3, device=DEVICE),
        wp.array({directions}, dtype=wp.vec3, device=DEVICE),
        wp.array({max_t}, dtype=wp.float32, device=DEVICE),
    ],
    outputs=[{outputs}],
    device=DEVICE,
)"""


def writer(base: str, device: str = "cpu") -> Writer:
    """The reproducer of the ``warp`` target on Warp device ``device``."""
    return Writer(
        library="Warp",
        distributions=("warp-lang",),
        pip="pip install warp-lang numpy",
        api=f"`wp.mesh_query_ray` in a kernel on device {device!r}",
        imports="import warp as wp",
        code=_CODE.format(
            device=device,
            kernel=kernel_source("closest"),
            launch=_launch("closest", "O", "D", "max_t", "t_out, face_out, u_out, v_out"),
        ),
        conversions=(
            "tmax: Warp's max_t is exclusive (t < max_t); max_t = nextafter(tmax, +inf) "
            "asks for t <= tmax, as robustray's adapter does.",
            "A miss (q.result false) is written as face -1, t = inf by the kernel.",
            "Occlusion: wp.mesh_query_ray_anyhit with the same max_t.",
        ),
        occluded_code=_OCCLUDED.format(
            kernel=kernel_source("anyhit"),
            launch=_launch(
                "anyhit", "OCC_O", "OCC_D", "np.nextafter(OCC_TMAX, np.float32(np.inf))", "hit_out"
            ),
        ),
    )
