"""C shared libraries as targets, through ctypes (docs/design.md section 6).

A library exports three symbols::

    void *rr_build(const float *vertices, int64_t n_vertices,
                   const int32_t *faces, int64_t n_faces);
    int   rr_intersect(void *scene, const float *origins, const float *directions,
                       const float *tmax, int64_t n_rays,
                       float *t_out, int32_t *prim_out, float *b1_out, float *b2_out);
    void  rr_release(void *scene);

``rr_build`` returns NULL on failure and must copy what it keeps. ``rr_intersect`` returns 0
on success; it writes t = +inf and prim = -1 for a miss. A library that does not compute
barycentrics leaves ``b1_out``/``b2_out`` alone: they are pre-filled with a NaN of a
distinctive payload; if every hit of the first batch with a hit still holds it, the
library's answers carry no "b1"/"b2" (so the "barycentrics" capability is discovered, not
declared; before any hit is seen, answers carry none). ``t_out`` and ``prim_out`` are
pre-filled with NaN and INT32_MIN, so a library that forgets to write them is caught by the
output validation rather than read as a miss.

Every array is passed through :func:`numpy.ctypeslib.ndpointer` argument types, which check
dtype, rank and C-contiguity at each call.
"""

from __future__ import annotations

import ctypes
import weakref
from pathlib import Path

import numpy as np
from numpy.ctypeslib import ndpointer

from .errors import SceneRefused, TargetUnusable

__all__ = ["SYMBOLS", "CIntersector", "CLibrary", "c_factory"]

#: The functions a C target library exports (docs/design.md section 6.3).
SYMBOLS = ("rr_build", "rr_intersect", "rr_release")

_F32_2D = ndpointer(np.float32, ndim=2, flags="C_CONTIGUOUS")
_I32_2D = ndpointer(np.int32, ndim=2, flags="C_CONTIGUOUS")
_F32_IN = ndpointer(np.float32, ndim=1, flags="C_CONTIGUOUS")
_F32_OUT = ndpointer(np.float32, ndim=1, flags="C_CONTIGUOUS,WRITEABLE")
_I32_OUT = ndpointer(np.int32, ndim=1, flags="C_CONTIGUOUS,WRITEABLE")

# A quiet NaN with a payload no arithmetic produces (default NaNs have payload 0).
_UNWRITTEN_BITS = np.uint32(0x7FC0DEAD)
_UNWRITTEN_PRIM = np.int32(np.iinfo(np.int32).min)


class CLibrary:
    """A loaded intersector library; calling it builds a scene (it is the factory)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = path.stem
        self.precision = "float32"
        # Whether rr_intersect fills b1_out/b2_out: None until a batch with a hit shows it.
        self.writes_barycentrics: bool | None = None
        if not path.is_file():
            raise TargetUnusable(f"C target library {str(path)!r} does not exist")
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:
            raise TargetUnusable(f"C target library {str(path)!r} does not load: {exc}") from exc
        missing = [s for s in SYMBOLS if not hasattr(lib, s)]
        if missing:
            raise TargetUnusable(
                f"C target library {str(path)!r} does not export "
                f"{', '.join(missing)}; a C target exports {', '.join(SYMBOLS)} with the "
                "signatures of docs/design.md section 6"
            )
        lib.rr_build.restype = ctypes.c_void_p
        lib.rr_build.argtypes = [_F32_2D, ctypes.c_int64, _I32_2D, ctypes.c_int64]
        lib.rr_intersect.restype = ctypes.c_int
        lib.rr_intersect.argtypes = [
            ctypes.c_void_p,
            _F32_2D,
            _F32_2D,
            _F32_IN,
            ctypes.c_int64,
            _F32_OUT,
            _I32_OUT,
            _F32_OUT,
            _F32_OUT,
        ]
        lib.rr_release.restype = None
        lib.rr_release.argtypes = [ctypes.c_void_p]
        self.lib = lib

    def __call__(self, vertices: np.ndarray, faces: np.ndarray) -> CIntersector:
        return CIntersector(self, vertices, faces)


class CIntersector:
    """One scene built by a C library; released when garbage-collected or by release()."""

    def __init__(self, library: CLibrary, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.name = library.name
        self.precision = "float32"
        self._library = library
        self._lib = library.lib
        v = np.ascontiguousarray(vertices)
        f = np.ascontiguousarray(faces)
        handle = self._lib.rr_build(v, v.shape[0], f, f.shape[0])
        if not handle:
            # A refusal of this scene: on the probe the target is unusable, on a later scene
            # it is an api.builds event (some libraries refuse tiny or zero-area triangles).
            raise SceneRefused(
                f"rr_build of {str(library.path)!r} returned NULL for a scene of "
                f"{v.shape[0]} vertices and {f.shape[0]} faces"
            )
        self._handle = handle
        self._finalizer = weakref.finalize(self, self._lib.rr_release, handle)

    def release(self) -> None:
        """Free the scene now (idempotent)."""
        self._finalizer()

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Call rr_intersect; return {"t", "prim"} and "b1", "b2" when the library wrote them."""
        if not self._finalizer.alive:
            raise RuntimeError("the scene was released; build a new one")
        n = origins.shape[0]
        t = np.full(n, np.nan, np.float32)
        prim = np.full(n, _UNWRITTEN_PRIM, np.int32)
        b1 = np.full(n, _UNWRITTEN_BITS, np.uint32).view(np.float32)
        b2 = np.full(n, _UNWRITTEN_BITS, np.uint32).view(np.float32)
        rc = self._lib.rr_intersect(
            self._handle,
            # No dtype cast here: ndpointer refuses anything but float32, never rounds.
            np.ascontiguousarray(origins),
            np.ascontiguousarray(directions),
            np.ascontiguousarray(tmax),
            n,
            t,
            prim,
            b1,
            b2,
        )
        if rc != 0:
            raise RuntimeError(f"rr_intersect returned error code {rc} (0 means success)")
        out = {"t": t, "prim": prim}
        hit = prim >= 0
        if self._library.writes_barycentrics is None and hit.any():
            # Learnt once per library from the first batch with a hit, so every answer of
            # one library has the same keys.
            written = (b1.view(np.uint32) != _UNWRITTEN_BITS) | (
                b2.view(np.uint32) != _UNWRITTEN_BITS
            )
            self._library.writes_barycentrics = bool(written[hit].any())
        if self._library.writes_barycentrics:
            out["b1"], out["b2"] = b1, b2
        return out


def c_factory(path: Path | str) -> CLibrary:
    """Load a C target library (TargetUnusable if it is missing, does not load or lacks symbols)."""
    return CLibrary(Path(path))
