"""Thin ctypes wrapper of the hostsim C API (``hostsim/include/plant.h``) for tests and scripts.

The library is ``build/host/libhostsim.so`` (``make hostsim``), or the file named by the
``HOSTSIM_LIB`` environment variable.

Example
-------
>>> from hostsim import Plant
>>> p = Plant("gains/models/nata-1997.toml", servo_ideal=1)   # doctest: +SKIP
>>> p.set_airspeed(10.0); p.step(); p.state()                 # doctest: +SKIP
"""

import ctypes
import os
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
N_STATES = 12

FLAG_STALL = 1 << 0
FLAG_STOP_PLUNGE = 1 << 1
FLAG_STOP_PITCH = 1 << 2
FLAG_SERVO_RATE = 1 << 3
FLAG_SERVO_TRAVEL = 1 << 4
FLAG_STICK_PLUNGE = 1 << 5
FLAG_STICK_PITCH = 1 << 6

ENC_PLUNGE = 0
ENC_PITCH = 1
PROFILE_LINEAR = 0
PROFILE_STEPS = 1


class PlantConfig(ctypes.Structure):
    """Mirror of ``plant_config_t``."""

    _fields_ = [
        ("tick_hz", ctypes.c_double),
        ("substeps", ctypes.c_int32),
        ("pwm_frame_hz", ctypes.c_double),
        ("servo_ideal", ctypes.c_int32),
        ("nonlinear_cam", ctypes.c_int32),
        ("friction", ctypes.c_int32),
        ("hard_stops", ctypes.c_int32),
        ("encoder_noise_counts", ctypes.c_double * 2),
        ("noise_seed", ctypes.c_uint64),
        ("rk4_stages", ctypes.c_int32),
    ]


class HostsimError(RuntimeError):
    """A plant_* call returned a negative error code."""


_lib = None
_D = ctypes.POINTER(ctypes.c_double)


def library():
    """Load (once) and return the hostsim shared library with its prototypes set."""
    global _lib
    if _lib is not None:
        return _lib
    path = os.environ.get("HOSTSIM_LIB", str(REPO / "build" / "host" / "libhostsim.so"))
    lib = ctypes.CDLL(path)
    P = ctypes.c_void_p
    sig = {
        "plant_config_default": (PlantConfig, []),
        "plant_create": (
            ctypes.c_int,
            [ctypes.c_char_p, ctypes.POINTER(PlantConfig), ctypes.POINTER(P), ctypes.c_char_p, ctypes.c_size_t],
        ),
        "plant_destroy": (None, [P]),
        "plant_set_airspeed_profile": (ctypes.c_int, [P, _D, _D, ctypes.c_size_t, ctypes.c_int]),
        "plant_set_initial_state": (ctypes.c_int, [P, _D]),
        "plant_write_servo_pulse_us": (ctypes.c_int, [P, ctypes.c_double]),
        "plant_write_flap_command_rad": (ctypes.c_int, [P, ctypes.c_double]),
        "plant_step": (ctypes.c_int, [P]),
        "plant_read_encoders": (None, [P, ctypes.POINTER(ctypes.c_uint16)]),
        "plant_get_state": (None, [P, _D]),
        "plant_servo_command_rad": (ctypes.c_double, [P]),
        "plant_airspeed_mps": (ctypes.c_double, [P]),
        "plant_time_s": (ctypes.c_double, [P]),
        "plant_tick": (ctypes.c_uint64, [P]),
        "plant_transition_steps": (ctypes.c_uint64, [P]),
        "plant_get_flags": (ctypes.c_uint32, [P]),
        "plant_get_latched_flags": (ctypes.c_uint32, [P]),
        "plant_add_gust": (ctypes.c_int, [P, ctypes.c_double, ctypes.c_double, ctypes.c_double]),
        "plant_add_impulse": (ctypes.c_int, [P, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double]),
        "plant_add_hand": (
            ctypes.c_int,
            [P, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double],
        ),
        "plant_inject_encoder_glitch": (
            ctypes.c_int,
            [P, ctypes.c_int, ctypes.c_uint64, ctypes.c_int32, ctypes.c_uint64],
        ),
        "plant_inject_encoder_dropout": (ctypes.c_int, [P, ctypes.c_int, ctypes.c_uint64, ctypes.c_uint64]),
        "plant_linear_matrices": (ctypes.c_int, [P, ctypes.c_double, _D, _D]),
        "plant_encoder_resolution": (None, [P, _D]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype = res
        f.argtypes = args
    _lib = lib
    return lib


def _ptr(a):
    return a.ctypes.data_as(_D)


def _check(rc, what):
    if rc < 0:
        raise HostsimError(f"{what} failed with code {rc}")


def _getter(name, doc=None):
    """A method returning ``name(plant)`` of the C API (one scalar of the plant)."""

    def get(self):
        return getattr(self._lib, name)(self._p)

    get.__doc__ = doc or f"``{name}()`` of the plant."
    return get


class Plant:
    """One simulated rig. Keyword arguments override fields of ``plant_config_default()``."""

    def __init__(self, model_path, **config):
        lib = library()
        cfg = lib.plant_config_default()
        for key, value in config.items():
            if key == "encoder_noise_counts":
                cfg.encoder_noise_counts[0], cfg.encoder_noise_counts[1] = value
            elif hasattr(cfg, key):
                setattr(cfg, key, value)
            else:
                raise TypeError(f"unknown plant_config_t field {key!r}")
        self._lib = lib
        self._p = ctypes.c_void_p()
        err = ctypes.create_string_buffer(512)
        rc = lib.plant_create(str(model_path).encode(), ctypes.byref(cfg), ctypes.byref(self._p), err, len(err))
        if rc < 0:
            raise HostsimError(err.value.decode())
        self.config = cfg

    def __del__(self):
        if getattr(self, "_p", None) and self._p.value:
            self._lib.plant_destroy(self._p)
            self._p = ctypes.c_void_p()

    def _call(self, name, *args):
        """``name(plant, *args)`` of the C API, a negative return raised as :class:`HostsimError`."""
        _check(getattr(self._lib, name)(self._p, *args), name)

    def set_airspeed(self, u_mps):
        self.set_airspeed_profile([0.0], [u_mps])

    def set_airspeed_profile(self, t_s, u_mps, mode=PROFILE_LINEAR):
        t = np.ascontiguousarray(t_s, dtype=float)
        u = np.ascontiguousarray(u_mps, dtype=float)
        self._call("plant_set_airspeed_profile", _ptr(t), _ptr(u), len(t), mode)

    def set_state(self, x):
        x = np.ascontiguousarray(x, dtype=float)
        assert x.shape == (N_STATES,)
        self._call("plant_set_initial_state", _ptr(x))

    def write_pulse_us(self, us):
        self._call("plant_write_servo_pulse_us", us)

    def write_flap_rad(self, rad):
        self._call("plant_write_flap_command_rad", rad)

    def step(self, n=1):
        for _ in range(n):
            self._call("plant_step")

    def state(self):
        x = np.zeros(N_STATES)
        self._lib.plant_get_state(self._p, _ptr(x))
        return x

    def encoders(self):
        c = (ctypes.c_uint16 * 2)()
        self._lib.plant_read_encoders(self._p, c)
        return int(c[0]), int(c[1])

    def encoder_resolution(self):
        r = np.zeros(2)
        self._lib.plant_encoder_resolution(self._p, _ptr(r))
        return r

    # one value of the plant, read by one C call each
    servo_command_rad = _getter("plant_servo_command_rad")
    airspeed = _getter("plant_airspeed_mps")
    time_s = _getter("plant_time_s")
    tick = _getter("plant_tick")
    transition_steps = _getter(
        "plant_transition_steps", "Sub-steps taken by the transition matrices rather than the four RK4 stages."
    )
    flags = _getter("plant_get_flags")
    latched_flags = _getter("plant_get_latched_flags")

    def add_gust(self, t0_s, duration_s, peak_mps):
        self._call("plant_add_gust", t0_s, duration_s, peak_mps)

    def add_impulse(self, t0_s, duration_s, force_n, moment_nm=0.0):
        self._call("plant_add_impulse", t0_s, duration_s, force_n, moment_nm)

    def add_hand(self, t0_s, ramp_s, hold_s, h_m, alpha_rad):
        """A hand pulls the wing to (h, alpha) from t0 over ramp_s, holds hold_s, lets go."""
        self._call("plant_add_hand", t0_s, ramp_s, hold_s, h_m, alpha_rad)

    def inject_glitch(self, channel, at_tick, jump_counts, duration_ticks=1):
        self._call("plant_inject_encoder_glitch", channel, at_tick, jump_counts, duration_ticks)

    def inject_dropout(self, channel, at_tick, duration_ticks):
        self._call("plant_inject_encoder_dropout", channel, at_tick, duration_ticks)

    def linear_matrices(self, u_mps):
        """A (12x12) and B (12x1) of the linear model at ``u_mps``."""
        A = np.zeros((N_STATES, N_STATES))
        B = np.zeros((N_STATES, 1))
        self._call("plant_linear_matrices", u_mps, _ptr(A), _ptr(B))
        return A, B

    def run(self, n_ticks, record=None):
        """Step ``n_ticks`` times; return states (n_ticks x 12) after each tick."""
        X = np.zeros((n_ticks, N_STATES))
        row = np.zeros(N_STATES)
        for k in range(n_ticks):
            self._call("plant_step")
            self._lib.plant_get_state(self._p, _ptr(row))
            X[k] = row
            if record is not None:
                record(k, self)
        return X
