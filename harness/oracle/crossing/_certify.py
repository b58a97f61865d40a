"""The certificates of a chunk of rays: vertex fans, edges, interiors and closed meshes,
assembled from the signs of :mod:`._signs` into the rows of :class:`Output`."""

from __future__ import annotations

import numpy as np

from robustray import Precision

from .. import triangle as tri
from . import _codes as codes
from ._signs import (
    R0,
    all_decided,
    decide_signs,
    face_need,
    fan_terms,
    mesh_need,
    mesh_terms,
    on_line,
    range_terms,
    side_terms,
)

__all__ = ["CHUNK_PAIRS", "Output", "certify_chunk"]

# Ray/face pairs per chunk: bounds the temporaries of the filters (about 40 float64 arrays).
CHUNK_PAIRS = 1 << 16


# ---- bookkeeping ----------------------------------------------------------------------------


class Output:
    """The result arrays, filled chunk by chunk: each attribute but ``evaluations`` is the
    :class:`~harness.oracle.crossing._codes.CrossingResult` field of its name."""

    def __init__(self, n: int):
        self.must_hit = np.zeros(n, bool)
        self.kind = np.zeros(n, np.int8)
        self.certificates = np.zeros(n, np.uint8)
        self.reason = np.zeros(n, np.int8)
        self.mesh_reason = np.zeros(n, np.int8)
        self.winding = np.full(n, codes.NO_WINDING, np.int32)
        self.mesh_winding = np.full(n, codes.NO_WINDING, np.int32)
        self.mesh_parity = np.full(n, -1, np.int8)
        self.face = np.full(n, -1, np.int64)
        self.filter_decided = np.zeros(n, bool)
        self.nonfinite = np.zeros(n, bool)
        self.evaluations = {
            k: [0, 0] for k in ("on_line", "ray_triangle", "faces", "range", "mesh")
        }

    def count(self, name: str, decided: np.ndarray) -> None:
        self.evaluations[name][0] += int(decided.size)
        self.evaluations[name][1] += int(decided.size - np.count_nonzero(decided))

    def result(self, force_exact: bool, prec: Precision) -> codes.CrossingResult:
        arrays = {k: v for k, v in vars(self).items() if k != "evaluations"}
        return codes.CrossingResult(
            **arrays,
            forced_exact=force_exact,
            precision=prec,
            evaluations={k: tuple(v) for k, v in self.evaluations.items()},
        )


def _canonical_ids(X: np.ndarray) -> np.ndarray:
    """(M, V) int64: for each vertex, the lowest index of a vertex with equal coordinates.

    Equal means equal as rationals (+0 and -0 are one point): a stable lexicographic sort per
    row puts equal points next to each other, in index order.
    """
    m, nv = X.shape[:2]
    if nv == 0:
        return np.zeros((m, 0), np.int64)
    order = np.lexsort((X[..., 2], X[..., 1], X[..., 0]), axis=-1)
    s = np.take_along_axis(X, order[..., None], axis=1)
    new = np.ones((m, nv), bool)
    new[:, 1:] = np.any(s[:, 1:] != s[:, :-1], axis=2)
    start = np.maximum.accumulate(np.where(new, np.arange(nv), 0), axis=1)
    canon = np.empty_like(order)
    np.put_along_axis(canon, order, np.take_along_axis(order, start, axis=1), axis=1)
    return canon


def _topology(cf: np.ndarray, nv: int) -> np.ndarray:
    """Per row of canonical faces (M, F, 3): 0 closed and consistently oriented, 1 closed
    (every undirected edge used exactly twice) but not oriented, 2 not closed."""
    m, nf = cf.shape[:2]
    if nf == 0 or m == 0:
        return np.zeros(m, np.int8)
    a, b = cf, np.roll(cf, -1, axis=2)  # edge k runs from corner k to corner k + 1
    loops = (a == b).any(axis=(1, 2))
    fwd = np.sort((a * nv + b).reshape(m, -1), axis=1)
    rev = np.sort((b * nv + a).reshape(m, -1), axis=1)
    dup = (fwd[:, 1:] == fwd[:, :-1]).any(axis=1)
    oriented = ~loops & ~dup & (fwd == rev).all(axis=1)
    und = np.sort((np.minimum(a, b) * nv + np.maximum(a, b)).reshape(m, -1), axis=1)
    if und.shape[1] % 2:  # 3F edge uses cannot pair up
        return np.where(oriented, 0, 2).astype(np.int8)
    # sorted, every key appears exactly twice: equal in pairs, different across pairs
    paired = (und[:, 0::2] == und[:, 1::2]).all(axis=1)
    paired &= (und[:, 1:-1:2] != und[:, 2::2]).all(axis=1)
    closed = ~loops & paired
    return np.where(oriented, 0, np.where(closed, 1, 2)).astype(np.int8)


def _any_by(index: np.ndarray, flag: np.ndarray, size: int) -> np.ndarray:
    return np.bincount(index, weights=flag.astype(np.float64), minlength=size) > 0


def _sum_by(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    return np.rint(np.bincount(index, weights=values.astype(np.float64), minlength=size)).astype(
        np.int64
    )


def _range_reason(t_sign: np.ndarray) -> np.ndarray:
    """The reason for a touched point with exact t of sign ``t_sign`` that is not in range."""
    return np.where(
        t_sign == 0, codes.AT_ORIGIN, np.where(t_sign < 0, codes.BEHIND_ORIGIN, codes.BEYOND_TMAX)
    )


def certify_chunk(out: Output, rows: slice, X, faces, O, D, T, prec, force_exact, parity) -> None:
    """Fill ``out[rows]`` for the rays (O, D, T) against their scenes X (M, V, 3)."""
    m, nv = X.shape[:2]
    nf = faces.shape[0]
    is32 = prec.name == "float32"
    dt = prec.dtype
    used = np.unique(faces)
    finite = np.isfinite(O).all(axis=1) & np.isfinite(D).all(axis=1)
    finite &= ~np.isnan(T) & (T != -np.inf)
    if used.size:
        finite &= np.isfinite(X[:, used]).all(axis=(1, 2))
    zero_dir = finite & (D == 0).all(axis=1)
    valid = finite & ~zero_dir
    exact_rows = np.zeros(m, np.int64)  # evaluations of each row sent to the exact tier

    def tally(name, pair_rows, decided):
        out.count(name, decided)
        exact_rows[:] += np.bincount(pair_rows[~decided], minlength=m)

    with np.errstate(invalid="ignore"):
        canon = _canonical_ids(np.where(np.isfinite(X), X, 0.0))
    cf = canon[:, faces]  # (M, F, 3)

    def corners(r, fc):
        """The three corners of faces ``fc`` in the scenes of rows ``r``."""
        return [X[r, faces[fc, k]] for k in range(3)]

    reason = np.full(m, codes.MISS, np.int8)
    winding = np.full(m, codes.NO_WINDING, np.int32)
    face = np.full(m, -1, np.int64)
    interior_ok = np.zeros(m, bool)
    edge_ok = np.zeros(m, bool)
    vertex_ok = np.zeros(m, bool)

    # -- vertices on the ray's line ----------------------------------------------------------
    vr = np.flatnonzero(valid)
    pr, pw = np.repeat(vr, used.size), np.tile(used, vr.size)
    on, t_sign, t_le, dec = on_line(O[pr], D[pr], X[pr, pw], T[pr], is32, force_exact)
    tally("on_line", pr, dec)
    vkey, first = np.unique(pr[on] * nv + canon[pr[on], pw[on]], return_index=True)
    vc_row, vc_g = vkey // nv, vkey % nv
    vc_t, vc_in = t_sign[on][first], (t_sign[on][first] > 0) & t_le[on][first]
    nvc = vkey.size
    incident = np.zeros((m, nf), bool)
    if nvc:
        match = cf[vc_row] == vc_g[:, None, None]  # (nvc, F, 3)
        ci, fj = np.nonzero(match.any(axis=2))
        corner = np.argmax(match[ci, fj], axis=1)
        repeated = match[ci, fj].sum(axis=1) > 1
        ri = vc_row[ci]
        incident[ri, fj] = True
        k1, k2 = (corner + 1) % 3, (corner + 2) % 3
        fan = [X[ri, faces[fj, k]] for k in (corner, k1, k2)]  # (V, A, B) of each face
        cols = np.concatenate([D[ri], *fan, np.broadcast_to(R0, (ri.size, 3))], axis=1)
        s, dec = decide_signs(fan_terms, face_need, cols, is32, force_exact)
        tally("faces", ri, dec)
        deg = repeated | ((s["n0"] == 0) & (s["n1"] == 0) & (s["n2"] == 0))
        sig = np.where(deg, 0, s["det"])
        # spokes: each W must be the A of exactly one face and the B of exactly one other
        a_id, b_id = cf[ri, fj, k1], cf[ri, fj, k2]
        keys, inv = np.unique(np.concatenate([ci * nv + a_id, ci * nv + b_id]), return_inverse=True)
        n_a = np.bincount(inv[: ci.size], minlength=keys.size)
        n_b = np.bincount(inv[ci.size :], minlength=keys.size)
        owner = keys // nv
        not_closed = _any_by(owner, n_a + n_b != 2, nvc)
        flipped = _any_by(owner, (n_a + n_b == 2) & (n_a != 1), nvc)
        any_deg = _any_by(ci, deg, nvc)
        parallel = _any_by(ci, ~deg & (sig == 0), nvc)
        pos, neg = _any_by(ci, sig > 0, nvc), _any_by(ci, sig < 0, nvc)
        covers = (sig != 0) & (s["sa"] == sig) & (s["sb"] == -sig)
        w = _sum_by(ci, np.where(covers, sig, 0), nvc)
        # The projected link (the segments A' B') is a cycle when every W is as often an A as
        # a B, and it avoids V' when each face has sigma != 0 or, seen edge-on, has A' and B'
        # on the same side of V' (parallel vectors d x a, d x b of equal lexicographic sign):
        # then w is its winding number around V', whatever the faces' other defects.
        cycle = ~_any_by(owner, n_a != n_b, nvc)
        avoids = (sig != 0) | ((s["sa"] != 0) & (s["sa"] == s["sb"]))
        defined = cycle & ~_any_by(ci, ~avoids, nvc)
        structural = np.select(
            [any_deg, not_closed, flipped, parallel, w == 0, pos & neg, np.abs(w) != 1],
            [
                codes.DEGENERATE_FACE,
                codes.FAN_NOT_CLOSED,
                codes.FLIPPED_FACE,
                codes.PARALLEL_FACE,
                codes.FOLDED,
            ]
            + [codes.MIXED_ORIENTATION, codes.WINDING_NOT_UNIT],
            codes.OK,
        )
        vc_reason = np.where(vc_in, structural, _range_reason(vc_t)).astype(np.int8)
        vc_wind = np.where(defined, w, codes.NO_WINDING)
        np.minimum.at(reason, vc_row, vc_reason)
        # the winding of the vertex behind each row's reason (lowest reason, then lowest id)
        order = np.lexsort((vc_reason, vc_row))
        firsts = order[np.r_[True, vc_row[order][1:] != vc_row[order][:-1]]]
        winding[vc_row[firsts]] = vc_wind[firsts]
        ok_c = vc_reason == codes.OK
        vertex_ok[vc_row[ok_c]] = True
        fan_face = np.full(nvc, np.iinfo(np.int64).max)
        np.minimum.at(fan_face, ci, fj)
        vface = np.full(m, np.iinfo(np.int64).max)
        np.minimum.at(vface, vc_row[ok_c], fan_face[ok_c])

    # -- the other faces: ray_triangle ---------------------------------------------------------
    rt_r, rt_f = np.nonzero(valid[:, None] & ~incident)
    range_pairs = []  # (rows, faces) of touched points out of range: where on the line?
    if rt_r.size:
        c0, c1, c2 = corners(rt_r, rt_f)
        res = tri.ray_triangle(
            O[rt_r].astype(dt),
            D[rt_r].astype(dt),
            c0.astype(dt),
            c1.astype(dt),
            c2.astype(dt),
            T[rt_r].astype(dt),
            prec=prec,
            force_exact=force_exact,
        )
        tally("ray_triangle", rt_r, res.filter_decided)
        code, which, inr = res.code, res.which.astype(np.int64), res.in_range
        hit = code == tri.INTERIOR
        ih = np.flatnonzero(hit & inr)
        interior_ok[rt_r[ih]] = True
        iface = np.full(m, np.iinfo(np.int64).max)
        np.minimum.at(iface, rt_r[ih], rt_f[ih])
        in_plane = np.zeros(m, bool)
        in_plane[rt_r[res.in_plane]] = True
        reason = np.where(in_plane & (reason == codes.MISS), codes.IN_PLANE, reason).astype(np.int8)
        io = np.flatnonzero(hit & ~inr)
        range_pairs.append((rt_r[io], rt_f[io]))

        # -- edges through whose relative interior the line passes ------------------------------
        ep = np.flatnonzero(code == tri.EDGE)
        if ep.size:
            er, ef, ew = rt_r[ep], rt_f[ep], which[ep]
            u, v = cf[er, ef, (ew + 1) % 3], cf[er, ef, (ew + 2) % 3]
            ekey = np.minimum(u, v) * nv + np.maximum(u, v)
            ukey, first, e_inv = np.unique(
                er * nv * nv + ekey, return_index=True, return_inverse=True
            )
            nec = ukey.size
            ec_row, ec_key = ukey // (nv * nv), ukey % (nv * nv)
            ec_in = np.zeros(nec, bool)
            ec_in[e_inv] = inr[ep]
            lo = [cf[..., (i + 1) % 3] for i in range(3)]
            hi = [cf[..., (i + 2) % 3] for i in range(3)]
            ek = np.stack(
                [
                    np.where(
                        lo[i] != hi[i], np.minimum(lo[i], hi[i]) * nv + np.maximum(lo[i], hi[i]), -1
                    )
                    for i in range(3)
                ],
                axis=2,
            )  # (M, F, 3): the key of the edge opposite each corner
            ci, fj, ei = np.nonzero(ek[ec_row] == ec_key[:, None, None])
            ri = ec_row[ci]
            c0, c1 = (ei + 1) % 3, (ei + 2) % 3
            cols = np.concatenate(
                [D[ri], X[ri, faces[fj, c0]], X[ri, faces[fj, c1]], X[ri, faces[fj, ei]]], axis=1
            )
            s, dec = decide_signs(side_terms, face_need, cols, is32, force_exact)
            tally("faces", ri, dec)
            deg = (s["n0"] == 0) & (s["n1"] == 0) & (s["n2"] == 0)
            forward = cf[ri, fj, c0] == ec_key[ci] // nv  # the face runs lo -> hi
            side = np.where(deg, 0, np.where(forward, s["det"], -s["det"]))
            pos, neg = _any_by(ci, side > 0, nec), _any_by(ci, side < 0, nec)
            ok = pos & neg
            structural = np.select(
                [
                    ok,
                    _any_by(ci, deg, nec),
                    np.bincount(ci, minlength=nec) == 1,
                    _any_by(ci, side == 0, nec),
                ],
                [codes.OK, codes.DEGENERATE_FACE, codes.OPEN_EDGE, codes.PARALLEL_FACE],
                codes.FOLDED,
            )
            ec_reason = np.where(ec_in, structural, codes.MISS).astype(np.int8)
            np.minimum.at(reason, ec_row, ec_reason)
            ok_c = ec_in & ok
            edge_ok[ec_row[ok_c]] = True
            eface = np.full(nec, np.iinfo(np.int64).max)
            np.minimum.at(eface, ci, fj)
            efrow = np.full(m, np.iinfo(np.int64).max)
            np.minimum.at(efrow, ec_row[ok_c], eface[ok_c])
            out_c = np.flatnonzero(~ec_in)
            range_pairs.append((er[first[out_c]], ef[first[out_c]]))

        # -- where the touched points that are out of range lie -----------------------------
        # (rows with a certificate keep OK, so their misses need no reason)
        rr = np.concatenate([p[0] for p in range_pairs])
        rf = np.concatenate([p[1] for p in range_pairs])
        keep = ~(interior_ok | edge_ok | vertex_ok)[rr]
        rr, rf = rr[keep], rf[keep]
        if rr.size:
            cols = np.concatenate([O[rr], D[rr], *corners(rr, rf)], axis=1)
            s, dec = decide_signs(range_terms, all_decided, cols, is32, force_exact)
            tally("range", rr, dec)
            np.minimum.at(reason, rr, _range_reason(s["num"] * s["det"]).astype(np.int8))

    # -- the closed-mesh certificate -------------------------------------------------------------
    # rows without coinciding vertices share the topology of the index faces
    distinct = (canon == np.arange(nv)).all(axis=1)
    status = np.empty(m, np.int8)
    status[distinct] = _topology(faces[None], nv)[0]
    status[~distinct] = _topology(cf[~distinct], nv)
    mesh_rows = valid & ((status == 0) | (parity & (status == 1)))
    mr, mf = np.nonzero(mesh_rows[:, None] & np.ones((1, nf), bool))
    wind = np.zeros(m, np.int64)
    count = np.zeros(m, np.int64)
    on_surface = np.zeros(m, bool)
    if mr.size:
        cols = np.concatenate([O[mr], *corners(mr, mf), np.broadcast_to(R0, (mr.size, 3))], axis=1)
        s, dec = decide_signs(mesh_terms, mesh_need, cols, is32, force_exact)
        tally("mesh", mr, dec)
        ln = s["n"]
        cross_ = (ln != 0) & (s["vol"] == ln) & (s["c0"] == ln) & (s["c1"] == ln) & (s["c2"] == ln)
        wind = _sum_by(mr, np.where(cross_, ln, 0), m)
        count = _sum_by(mr, cross_, m)
        touch = (ln != 0) & (s["vol"] == 0) & (s["q0"] >= 0) & (s["q1"] >= 0) & (s["q2"] >= 0)
        on_surface = _any_by(mr, touch, m)
    inside = np.where(status == 0, wind != 0, count % 2 == 1)
    mesh_reason = np.select(
        [
            ~finite,
            zero_dir,
            status == 2,
            (status == 1) & (not parity),
            on_surface,
            ~inside,
            np.isfinite(T),
        ],
        [
            codes.NONFINITE,
            codes.ZERO_DIRECTION,
            codes.MESH_NOT_CLOSED,
            codes.MESH_NOT_ORIENTED,
            codes.ORIGIN_ON_SURFACE,
        ]
        + [codes.OUTSIDE, codes.TMAX_FINITE],
        codes.OK,
    ).astype(np.int8)
    mesh_ok = mesh_reason == codes.OK

    # -- per row ---------------------------------------------------------------------------------
    reason[interior_ok | edge_ok | vertex_ok] = codes.OK
    reason[~finite] = codes.NONFINITE
    reason[zero_dir] = codes.ZERO_DIRECTION
    kind = np.select(
        [interior_ok, edge_ok, vertex_ok, mesh_ok],
        [codes.INTERIOR, codes.EDGE, codes.VERTEX, codes.INSIDE_MESH],
        codes.NONE,
    ).astype(np.int8)
    bits = (
        interior_ok.astype(np.uint8)
        | (edge_ok.astype(np.uint8) << 1)
        | (vertex_ok.astype(np.uint8) << 2)
        | (mesh_ok.astype(np.uint8) << 3)
    )
    if rt_r.size:
        face = np.where(kind == codes.INTERIOR, iface, face)
        if ep.size:
            face = np.where(kind == codes.EDGE, efrow, face)
    if nvc:
        face = np.where(kind == codes.VERTEX, vface, face)
    face = np.where(kind == codes.NONE, -1, np.where(kind == codes.INSIDE_MESH, -1, face))

    out.must_hit[rows] = kind != codes.NONE
    out.kind[rows] = kind
    out.certificates[rows] = bits
    out.reason[rows] = reason
    out.mesh_reason[rows] = mesh_reason
    out.winding[rows] = winding
    # (no winding number exists for an origin on the surface)
    counted = mesh_rows & ~on_surface
    out.mesh_winding[rows] = np.where(counted & (status == 0), wind, codes.NO_WINDING)
    out.mesh_parity[rows] = np.where(counted, count % 2, -1)
    out.face[rows] = face
    out.filter_decided[rows] = (exact_rows == 0) & (~force_exact | ~finite)
    out.nonfinite[rows] = ~finite
