"""Loads the native binding (host/csrc/dwt_capi.cpp + lib/dwt) with ctypes and declares the
prototypes. Use dwt.model for a numpy-friendly API; this module is the raw layer.

Where the shared object is looked for, in order: $DWT_CAPI_LIB, then this package folder
(where `pip install -e host` and `python -m dwt.build` put it). In a source checkout the
object is rebuilt automatically when lib/dwt or the shim is newer than it (set
DWT_NO_AUTOBUILD=1 to turn that off)."""
from __future__ import annotations

import ctypes
import os
import sys
import threading
from pathlib import Path
from typing import Optional

from . import _build

c_double_p = ctypes.POINTER(ctypes.c_double)
c_size_t_p = ctypes.POINTER(ctypes.c_size_t)
c_uint8_p = ctypes.POINTER(ctypes.c_uint8)


class NativeLibraryError(RuntimeError):
    """The native binding is missing or could not be loaded/built."""


class SimConfig(ctypes.Structure):
    """struct dwt_sim_config in dwt_capi.cpp."""
    _fields_ = [
        ("kind", ctypes.c_int32),
        ("mode", ctypes.c_int32),
        ("dynamics", ctypes.c_int32),
        ("steps_per_control", ctypes.c_int32),
        ("steps_per_sample", ctypes.c_int32),
        ("n_steps", ctypes.c_int32),
        ("rho", ctypes.c_double),
        ("dt", ctypes.c_double),
        ("x5", ctypes.c_double),
        ("y5", ctypes.c_double),
        ("th5", ctypes.c_double),
        ("alpha", ctypes.c_double),
        ("plant_inertia_scale", ctypes.c_double),
        ("plant_wheel_radius", ctypes.c_double),
        ("loop", ctypes.c_int32),
        ("pad", ctypes.c_int32),
        ("motor_coulomb", ctypes.c_double),
        ("motor_viscous", ctypes.c_double),
        ("comp_coulomb", ctypes.c_double),
        ("comp_viscous", ctypes.c_double),
        ("joint_viscous", ctypes.c_double),
        ("joint_coulomb", ctypes.c_double),
        ("comp_joint_coulomb", ctypes.c_double),
        ("comp_joint_viscous", ctypes.c_double),
        ("alpha_sensor", ctypes.c_int32),
        ("plant_virtual_work", ctypes.c_int32),
        ("front_axle_viscous", ctypes.c_double),
        ("front_axle_coulomb", ctypes.c_double),
        ("rear_axle_viscous", ctypes.c_double),
        ("rear_axle_coulomb", ctypes.c_double),
        ("rear_track", ctypes.c_double),
        ("rear_wheel_radius", ctypes.c_double),
    ]


class SimStats(ctypes.Structure):
    """struct dwt_sim_stats in dwt_capi.cpp."""
    _fields_ = [
        ("peak_tau1", ctypes.c_double),
        ("peak_tau2", ctypes.c_double),
        ("rms_path_error", ctypes.c_double),
        ("max_path_error", ctypes.c_double),
        ("final_energy", ctypes.c_double),
        ("rows", ctypes.c_int32),
        ("reserved", ctypes.c_int32),
        ("max_alpha_error", ctypes.c_double),
    ]


_lock = threading.Lock()
_lib: Optional[ctypes.CDLL] = None


def library_path() -> Path:
    env = os.environ.get("DWT_CAPI_LIB")
    if env:
        return Path(env)
    return _build.PACKAGE_DIR / _build.shared_object_name()


def _maybe_build(path: Path) -> None:
    """Builds or refreshes the shared object from a source checkout if needed."""
    if os.environ.get("DWT_CAPI_LIB") or os.environ.get("DWT_NO_AUTOBUILD"):
        return
    lib_src = _build.find_lib_src(_build.PACKAGE_DIR)
    capi = _build.find_capi_source(_build.PACKAGE_DIR)
    if lib_src is None or capi is None or not _build.library_sources(lib_src):
        return
    if path.exists() and path.stat().st_mtime >= _build.newest_source_mtime(lib_src, capi):
        return
    if not os.access(path.parent, os.W_OK):
        return
    print(f"dwt: building the native binding {path.name} from {lib_src} ...", file=sys.stderr)
    try:
        _build.compile_capi(path, lib_src, capi)
    except _build.BuildError as e:
        if not path.exists():
            raise NativeLibraryError(str(e)) from e
        print(f"dwt: warning: rebuild failed, using the existing binding:\n{e}", file=sys.stderr)


def _declare(lib: ctypes.CDLL) -> None:
    d, i, sz, vp = ctypes.c_double, ctypes.c_int, ctypes.c_size_t, None
    protos = {
        "dwt_capi_version": (i, []),
        "dwt_sizeof_real": (i, []),
        "dwt_params": (vp, [c_double_p]),
        "dwt_motor_params": (vp, [c_double_p]),
        "dwt_validate_params": (i, []),
        "dwt_status_name": (ctypes.c_char_p, [i]),
        "dwt_rho_min": (d, []),
        "dwt_inertia": (vp, [d, c_double_p]),
        "dwt_inertia_derivative": (vp, [d, c_double_p]),
        "dwt_coriolis": (vp, [d, d, d, c_double_p]),
        "dwt_forward_dynamics": (i, [i, d, d, d, d, d, c_double_p]),
        "dwt_plant_step": (i, [i, c_double_p, d, d, d]),
        "dwt_kinetic_energy": (d, [c_double_p]),
        "dwt_output_matrix": (vp, [c_double_p]),
        "dwt_output_matrix_inverse": (vp, [c_double_p]),
        "dwt_alpha_rate": (d, [d, d, d]),
        "dwt_chassis_twist": (vp, [d, d, d, c_double_p]),
        "dwt_chassis_pose": (vp, [c_double_p, c_double_p]),
        "dwt_chassis_pose_n": (vp, [sz, c_double_p, c_double_p, c_double_p, c_double_p,
                                    c_double_p, c_double_p, c_double_p]),
        "dwt_integrate_pose": (vp, [c_double_p, d, d, d]),
        "dwt_integrate_carrier": (vp, [c_double_p, d, d, d]),
        "dwt_motor_speed_matrix": (vp, [d, c_double_p]),
        "dwt_motor_speeds": (vp, [d, d, d, c_double_p]),
        "dwt_wheel_rates": (vp, [d, d, d, c_double_p]),
        "dwt_motor_torques": (vp, [d, d, c_double_p]),
        "dwt_wheel_torques": (vp, [d, d, c_double_p]),
        "dwt_motor_torques_virtual_work": (vp, [d, d, d, c_double_p]),
        "dwt_wheel_torques_virtual_work": (vp, [d, d, d, c_double_p]),
        "dwt_trajectory_duration": (d, [i]),
        "dwt_paper_rho": (d, [i]),
        "dwt_trajectory_sample": (i, [i, sz, c_double_p, c_double_p]),
        "dwt_gain_matrix": (vp, [d, d, c_double_p]),
        "dwt_saturate": (vp, [d, d, d, c_double_p]),
        "dwt_wheel_torque": (i, [i, d, d, d, d, d, d, d, d, c_double_p]),
        "dwt_sim_columns": (i, []),
        "dwt_sizeof_sim_config": (sz, []),
        "dwt_sizeof_sim_stats": (sz, []),
        "dwt_sim_rows": (ctypes.c_int32, [ctypes.POINTER(SimConfig)]),
        "dwt_simulate": (i, [ctypes.POINTER(SimConfig), c_double_p, ctypes.c_int32,
                             ctypes.POINTER(SimStats)]),
        "dwt_friction_limits": (vp, [i, c_double_p]),
        "dwt_friction_ok": (i, [i, d, d]),
        "dwt_friction_torque": (d, [d, d, d]),
        "dwt_link_sizeof_friction": (sz, []),
        "dwt_link_friction_pages": (i, []),
        "dwt_link_alpha_layout": (i, [c_size_t_p, i]),
        "dwt_link_status_page": (i, [i, c_uint8_p, c_uint8_p, i]),
        "dwt_alpha_of_reading": (d, [i, i, i]),
        "dwt_link_sizeof_telemetry": (sz, []),
        "dwt_link_sizeof_start": (sz, []),
        "dwt_link_sizeof_manual": (sz, []),
        "dwt_link_sizeof_stop": (sz, []),
        "dwt_link_sizeof_config": (sz, []),
        "dwt_link_schema_version": (i, []),
        "dwt_link_state_chassis": (i, []),
        "dwt_link_max_payload": (sz, []),
        "dwt_link_telemetry_field_count": (i, []),
        "dwt_link_telemetry_layout": (i, [c_size_t_p, c_size_t_p, ctypes.c_char_p, sz]),
        "dwt_link_crc16": (ctypes.c_uint16, [c_uint8_p, sz]),
        "dwt_link_encode_frame": (sz, [c_uint8_p, sz, c_uint8_p]),
        "dwt_link_decode_stream": (i, [c_uint8_p, sz, c_uint8_p, sz, c_size_t_p, i,
                                       ctypes.POINTER(ctypes.c_int)]),
        "dwt_path_max_waypoints": (i, []),
        "dwt_path_default_gains": (vp, [c_double_p]),
        "dwt_path_new": (ctypes.c_void_p, [c_double_p, i, c_double_p,
                                           ctypes.POINTER(ctypes.c_int)]),
        "dwt_path_free": (vp, [ctypes.c_void_p]),
        "dwt_path_duration": (d, [ctypes.c_void_p]),
        "dwt_path_segment_count": (i, [ctypes.c_void_p]),
        "dwt_path_segment": (i, [ctypes.c_void_p, i, c_double_p]),
        "dwt_path_at": (vp, [ctypes.c_void_p, sz, c_double_p, c_double_p,
                             ctypes.POINTER(ctypes.c_int)]),
        "dwt_path_track": (i, [ctypes.c_void_p, d, c_double_p, c_double_p, c_double_p, d, d,
                               c_double_p]),
    }
    for name, (res, args) in protos.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args


def lib() -> ctypes.CDLL:
    """The loaded binding (built first if needed). Raises NativeLibraryError."""
    global _lib
    with _lock:
        if _lib is not None:
            return _lib
        path = library_path()
        _maybe_build(path)
        if not path.exists():
            raise NativeLibraryError(
                f"native binding {path} not found: build it with `python -m dwt.build` "
                "(or `make host-build`) once lib/dwt/src/*.cpp exist")
        try:
            handle = ctypes.CDLL(str(path))
            _declare(handle)
        except (OSError, AttributeError) as e:
            raise NativeLibraryError(f"cannot load the native binding {path}: {e}") from e
        if handle.dwt_sizeof_sim_config() != ctypes.sizeof(SimConfig) or \
                handle.dwt_sizeof_sim_stats() != ctypes.sizeof(SimStats):
            raise NativeLibraryError(f"{path} does not match dwt/_native.py (rebuild it)")
        _lib = handle
        return handle
