"""ctypes mirror of firmware/core structs used by the firmware tests (gains.h, obs.h)."""

import ctypes as C
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
NS, NO = 16, 2


class QFmt(C.Structure):
    _fields_ = [(n, C.c_int8) for n in ("phi", "gamma", "l", "c", "k", "x", "y", "u")]


class GainsEntry(C.Structure):
    _fields_ = [
        ("n_states", C.c_uint16),
        ("airspeed_lo_m_s", C.c_float),
        ("airspeed_hi_m_s", C.c_float),
        ("design_airspeed_m_s", C.c_float),
        ("tick_hz", C.c_float),
        ("PhiT", C.c_float * (NS * NS)),  # Phi by columns: Phi[i, j] = PhiT[j * NS + i]
        ("Gamma", C.c_float * NS),
        ("LT", C.c_float * (NO * NS)),  # L by columns: L[i, m] = LT[m * NS + i]
        ("C", C.c_float * (NO * NS)),
        ("K", C.c_float * NS),
        ("q", QFmt),
        ("Phi_q", C.c_int32 * (NS * NS)),
        ("Gamma_q", C.c_int32 * NS),
        ("L_q", C.c_int32 * (NS * NO)),
        ("C_q", C.c_int32 * (NO * NS)),
        ("K_q", C.c_int32 * NS),
        ("digest", C.c_uint8 * 32),
        ("q_nosat_rows", C.c_uint32),
        ("c_col1", C.c_uint8 * NO),
    ]


class ObsState(C.Structure):
    _fields_ = [("xhat", C.c_float * NS), ("xhat_q", C.c_int32 * NS), ("innov", C.c_float * NO)]


class GainsParams(C.Structure):
    _fields_ = [("tick_hz", C.c_float)]


def load(build):
    """Load build/host/libcore_<build>.so with argtypes set."""
    lib = C.CDLL(str(ROOT / "build" / "host" / f"libcore_{build}.so"))
    lib.obs_init.argtypes = [C.POINTER(ObsState)]
    lib.obs_step.argtypes = [C.POINTER(ObsState), C.POINTER(GainsEntry), C.POINTER(C.c_float), C.c_float]
    lib.obs_step.restype = C.c_int
    lib.obs_xhat.argtypes = [C.POINTER(ObsState), C.POINTER(GainsEntry), C.POINTER(C.c_float)]
    lib.ctl_feedback_rad.argtypes = [C.POINTER(GainsEntry), C.POINTER(ObsState)]
    lib.ctl_feedback_rad.restype = C.c_float
    lib.gains_entry_finalize.argtypes = [C.POINTER(GainsEntry)]
    lib.gains_entry_validate.argtypes = [C.POINTER(GainsEntry), C.POINTER(GainsParams)]
    lib.obs_numeric_build.restype = C.c_char_p
    return lib
