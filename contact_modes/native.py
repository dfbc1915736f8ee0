"""The compiled mechanics kernels: C ports of :mod:`contact_modes._kernel` and
:mod:`contact_modes.sound` (``contact_modes/_native/*.c``), built by ``pip install`` as the
shared library ``contact_modes._native_lib`` and called through :mod:`ctypes`.

They are the default backend: nothing compiles at run time, so the first run after an install
is as fast as any other. The C functions mirror the Python ones operation for operation (built
without fused multiply-add), so all three backends (native, numba, pure Python) give the same
bits; ``tests/test_native.py`` compares them.

Each wrapper here has the signature of the Python kernel it replaces (same arguments, same
return values, ``out`` arrays filled in place), so callers do not know which backend runs.
Arrays must be C-contiguous float64 / int64, as :mod:`contact_modes.cones` builds them.
"""

from __future__ import annotations

import ctypes
import importlib.util
from pathlib import Path

import numpy as np

LIB_NAME = "contact_modes._native_lib"

_c_double = ctypes.c_double
_c_int64 = ctypes.c_int64
_vp = ctypes.c_void_p


class KMode(ctypes.Structure):
    """``k_mode`` of kernel.h: an encoded contact mode (cones.EncodedMode)."""

    _fields_ = [("kind", _c_int64), ("omega", _c_double), ("ctype", _vp), ("cidx", _vp),
                ("eidx", _vp), ("along", _vp), ("slide", _vp), ("snormal", _vp)]


class KBatch(ctypes.Structure):
    """``k_batch`` of kernel.h: model parameters at m box points (cones.ParamBatch)."""

    _fields_ = [("m", _c_int64), ("nv", _c_int64), ("ns_stride", _c_int64),
                ("nc_stride", _c_int64), ("grasp_off", _vp), ("com", _vp), ("mass", _vp),
                ("verts", _vp), ("surf_mu", _vp), ("corner_mu", _vp), ("tau", _vp)]


class KSound(ctypes.Structure):
    """``k_sound`` of kernel.h: the extra arguments of sound.sound_batch."""

    _fields_ = [("fingers", _c_double), ("kappa", _c_double), ("base0", _vp), ("bdim", _vp),
                ("bhw", _vp), ("nb", _c_int64), ("nv", _c_int64), ("ns", _c_int64),
                ("nc", _c_int64), ("ndim", _c_int64), ("tol", _c_double), ("budget", _c_int64)]


_P = ctypes.POINTER
_SIGNATURES = {
    "k_contact_geometry": (None, [_c_int64, _c_double, _c_double, _c_double, _P(KMode), _vp,
                                  _c_int64, _vp, _vp, _vp]),
    "k_loads": (ctypes.c_int, [_c_double, _c_double, _c_double, _P(KMode), _vp, _c_double, _vp,
                               _c_int64, _vp, _vp, _vp]),
    "k_arc_setup": (ctypes.c_int, [_vp] * 5),
    "k_direction_ellipse": (None, [_vp] * 7),
    "k_seg_range": (None, [_vp, _c_double, _c_double, _vp]),
    "k_admissible_pieces": (ctypes.c_int, [_vp] * 3),
    "k_cone_from_loads": (ctypes.c_int, [_vp] * 3),
    "k_cone_slide1": (ctypes.c_int, [_vp, _vp, _c_double, _c_double, _c_double, _vp]),
    "k_cones_batch": (None, [_c_double, _c_double, _c_double, _P(KMode), _P(KBatch), _vp, _vp,
                             _vp]),
    "k_intersect_batch": (ctypes.c_int, [_c_int64, _vp, _vp, _vp, _vp, _vp, _vp]),
    "k_robust_batch": (ctypes.c_int, [_c_double, _c_double, _c_double, _P(KMode), _P(KBatch),
                                      _vp, _vp, _vp, _vp, _vp, _vp]),
    "k_sound_batch": (ctypes.c_int, [_c_double, _c_double, _c_double, _P(KMode), _P(KBatch),
                                     _vp, _vp, _vp, _P(KSound), _vp, _vp, _vp]),
}

_OPTIONAL = ("k_sound_batch",)  # a build without the sound cone still serves the kernel
_STATE: dict[str, object] = {}


def library_path() -> Path | None:
    """Where the built library is, or ``None`` when this install has none."""
    spec = importlib.util.find_spec(LIB_NAME)
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin)


def load() -> ctypes.CDLL | None:
    """The loaded library (once per process), or ``None`` when it is not built or lacks a
    symbol (an older build): then the numba or pure-Python kernels run."""
    if "lib" not in _STATE:
        lib = None
        path = library_path()
        if path is not None:
            try:
                lib = ctypes.CDLL(str(path))
                for name, (res, args) in _SIGNATURES.items():
                    fn = getattr(lib, name, None)
                    if fn is None and name in _OPTIONAL:
                        continue
                    fn = getattr(lib, name)
                    fn.restype = res
                    fn.argtypes = args
            except (OSError, AttributeError):
                lib = None
        _STATE["lib"] = lib
    return _STATE["lib"]  # type: ignore[return-value]


def available(sound: bool = False) -> bool:
    """Whether the compiled kernels (with ``sound``: also the sound cone) can be used."""
    lib = load()
    return lib is not None and (not sound or hasattr(lib, "k_sound_batch"))


_addressof = ctypes.addressof
_from_buffer = ctypes.c_char.from_buffer


def _ptr(a: np.ndarray) -> int:
    """Address of a C-contiguous array's data (``from_buffer`` is 3x faster than
    ``a.ctypes.data``; it refuses empty and read-only arrays, which take the slow way)."""
    try:
        return _addressof(_from_buffer(a))
    except (TypeError, ValueError, BufferError):
        if not a.flags.c_contiguous:
            raise ValueError("the mechanics kernels need C-contiguous arrays") from None
        return a.ctypes.data


_MODES: dict[int, tuple] = {}  # id(ctype array) -> (arrays, KMode): modes are few and long-lived


def _mode(omega, kind, ctype, cidx, eidx, along, slide, snormal) -> KMode:
    key = id(ctype)
    hit = _MODES.get(key)
    arrays = (ctype, cidx, eidx, along, slide, snormal)
    if hit is not None and all(x is y for x, y in zip(hit[0], arrays, strict=True)) \
            and hit[1].kind == kind and hit[1].omega == omega:
        return hit[1]
    md = KMode(int(kind), float(omega), _ptr(ctype), _ptr(cidx), _ptr(eidx), _ptr(along),
               _ptr(slide), _ptr(snormal))
    if len(_MODES) >= 256:  # the cache holds its arrays alive: keep it bounded
        _MODES.pop(next(iter(_MODES)))
    _MODES[key] = (arrays, md)
    return md


def _batch(grasp_off, com, mass, verts, surf_mu, corner_mu, tau) -> KBatch:
    return KBatch(mass.shape[0], verts.shape[1], surf_mu.shape[1], corner_mu.shape[1],
                  _ptr(grasp_off), _ptr(com), _ptr(mass), _ptr(verts), _ptr(surf_mu),
                  _ptr(corner_mu), _ptr(tau))


# ------------------------------------------------------------------------------------------
# wrappers with the signatures of contact_modes._kernel
# ------------------------------------------------------------------------------------------

def contact_geometry(j, phi, gx, gy, ctype, cidx, eidx, along, snormal, verts, surf_mu, corner_mu):
    out = np.empty(5)
    # contact geometry reads no kind, rotation sense or slide: NULL for the slide array
    md = KMode(0, 1.0, _ptr(ctype), _ptr(cidx), _ptr(eidx), _ptr(along), 0, _ptr(snormal))
    load().k_contact_geometry(int(j), float(phi), float(gx), float(gy), ctypes.byref(md),
                              _ptr(verts), verts.shape[0], _ptr(surf_mu), _ptr(corner_mu),
                              _ptr(out))
    return float(out[0]), float(out[1]), float(out[2]), float(out[3]), float(out[4])


def loads(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, com, mass, verts,
          surf_mu, corner_mu, out):
    md = _mode(omega, kind, ctype, cidx, eidx, along, slide, snormal)
    com = np.ascontiguousarray(com, dtype=float)
    return load().k_loads(float(phi), float(gx), float(gy), ctypes.byref(md), _ptr(com),
                          float(mass), _ptr(verts), verts.shape[0], _ptr(surf_mu),
                          _ptr(corner_mu), _ptr(out))


def arc_setup(G, w1, w2, tau, arc):
    return load().k_arc_setup(_ptr(G), _ptr(w1), _ptr(w2), _ptr(tau), _ptr(arc))


def direction_ellipse(G, w1, w2, e, tau, arc, dell):
    load().k_direction_ellipse(_ptr(G), _ptr(w1), _ptr(w2), _ptr(e), _ptr(tau), _ptr(arc),
                               _ptr(dell))


def seg_range(dell, a, b, res):
    load().k_seg_range(_ptr(dell), float(a), float(b), _ptr(res))


def admissible_pieces(arc, dell, pieces):
    return load().k_admissible_pieces(_ptr(arc), _ptr(dell), _ptr(pieces))


def cone_from_loads(L, tau, res, work):
    return load().k_cone_from_loads(_ptr(L), _ptr(tau), _ptr(res))


def cone_slide1(L, tau, tx, ty, sl, res):
    return load().k_cone_slide1(_ptr(L), _ptr(tau), float(tx), float(ty), float(sl), _ptr(res))


def cones_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, grasp_off,
                com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status):
    md = _mode(omega, kind, ctype, cidx, eidx, along, slide, snormal)
    b = _batch(grasp_off, com, mass, verts, surf_mu, corner_mu, tau)
    load().k_cones_batch(float(phi), float(gx), float(gy), ctypes.byref(md), ctypes.byref(b),
                         _ptr(lo), _ptr(hi), _ptr(status))


def intersect_batch(lo, hi, status):
    out = np.empty(2)
    split = np.zeros(1, dtype=np.int64)
    st = load().k_intersect_batch(lo.shape[0], _ptr(lo), _ptr(hi), _ptr(status), _ptr(out),
                                  _ptr(out) + 8, _ptr(split))
    return float(out[0]), float(out[1]), int(st), bool(split[0])


class Prepared:
    """The structs of one oracle's argument tuple, built once (the planners' hot path calls
    the same oracle per propagation step)."""

    def __init__(self, args: tuple, extra: tuple | None = None) -> None:
        (omega, kind, ctype, cidx, eidx, along, slide, snormal, grasp_off, com, mass, verts,
         surf_mu, corner_mu, tau, lo, hi, status) = args
        self._keep = args if extra is None else args + extra  # the arrays must outlive the structs
        self.mode = _mode(omega, kind, ctype, cidx, eidx, along, slide, snormal)
        self.batch = _batch(grasp_off, com, mass, verts, surf_mu, corner_mu, tau)
        self.pmode = ctypes.byref(self.mode)
        self.pbatch = ctypes.byref(self.batch)
        self.lo, self.hi, self.st = _ptr(lo), _ptr(hi), _ptr(status)
        self.out = np.empty(2)
        self.flags = np.zeros(2, dtype=np.int64)
        self.pout, self.pflags = _ptr(self.out), _ptr(self.flags)
        self.sound = None
        if extra is not None:
            (fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim, tol, budget, stats) = extra
            self.sound = KSound(float(fingers), float(kappa), _ptr(base0), _ptr(bdim), _ptr(bhw),
                                base0.shape[0], int(nv), int(ns), int(nc), int(ndim), float(tol),
                                int(budget))
            self.psound = ctypes.byref(self.sound)
            self.pstats = _ptr(stats)
        lib = load()
        self._robust = lib.k_robust_batch
        self._sound = getattr(lib, "k_sound_batch", None)

    def robust_batch(self, phi: float, gx: float, gy: float):
        """As _kernel.robust_batch: (lo, hi, status, split)."""
        st = self._robust(phi, gx, gy, self.pmode, self.pbatch, self.lo, self.hi, self.st,
                          self.pout, self.pout + 8, self.pflags)
        return float(self.out[0]), float(self.out[1]), st, bool(self.flags[0])

    def sound_batch(self, phi: float, gx: float, gy: float):
        """As sound.sound_batch: (lo, hi, status, code)."""
        code = self._sound(phi, gx, gy, self.pmode, self.pbatch, self.lo, self.hi, self.st,
                           self.psound, self.pstats, self.pout, self.pflags)
        return float(self.out[0]), float(self.out[1]), int(self.flags[0]), code


def robust_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, grasp_off,
                 com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status):
    p = Prepared((omega, kind, ctype, cidx, eidx, along, slide, snormal, grasp_off, com, mass,
                  verts, surf_mu, corner_mu, tau, lo, hi, status))
    return p.robust_batch(float(phi), float(gx), float(gy))


def sound_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, grasp_off,
                com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status, fingers, kappa, base0,
                bdim, bhw, nv, ns, nc, ndim, tol, budget, stats):
    p = Prepared((omega, kind, ctype, cidx, eidx, along, slide, snormal, grasp_off, com, mass,
                  verts, surf_mu, corner_mu, tau, lo, hi, status),
                 (fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim, tol, budget, stats))
    return p.sound_batch(float(phi), float(gx), float(gy))


KERNEL_WRAPPERS = ("contact_geometry", "loads", "arc_setup", "direction_ellipse", "seg_range",
                   "admissible_pieces", "cone_from_loads", "cone_slide1", "cones_batch",
                   "intersect_batch", "robust_batch")
SOUND_WRAPPERS = ("sound_batch",)
