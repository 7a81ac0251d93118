"""Write C3D files with ezc3d from a known motion: markers by forward kinematics, analog forces.

The motion is the synthesiser's (exact q, qd, qdd and forces through ``exact_state``,
``handle_force``, ``seat_force``); the markers are the open-chain joint points
(``model/open_chain.chain_state``), set off laterally (x) so that only their sagittal
projection is the model's; the handle has two markers either side of the hand.
"""

from dataclasses import dataclass, field

import ezc3d
import numpy as np

from ergorow_ros.model.open_chain import chain_state
from ergorow_ros.model.params import paper_params
from ergorow_ros.synth import SynthConfig, exact_state, handle_force, seat_force

MARKERS = {'RANK': 0, 'RKNE': 1, 'RGTR': 2, 'L1': 3, 'RSHO': 4, 'RELB': 5}
"""Marker label -> open-chain joint point (ankle, knee, hip, lumbar, shoulder, elbow)."""
LATERAL = {'RANK': 0.12, 'RKNE': 0.11, 'RGTR': 0.17, 'L1': 0.0, 'RSHO': 0.19, 'RELB': 0.22}
HANDLE_HALF_WIDTH = 0.25

# the analog calibration of the default mapping's channels: volts = force / gain + offset
HANDLE_GAIN = 250.0      # N/V, chain tension (positive while pulling)
HANDLE_OFFSET_V = 0.04
SEAT_GAIN = 400.0
SEAT_OFFSET_V = -0.02


@dataclass
class LabFile:
    """A C3D's truth: stamps and exact values at the marker frames and analog samples."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    analog_t: np.ndarray
    handle_fy: np.ndarray
    handle_fz: np.ndarray
    seat_fz: np.ndarray
    cfg: SynthConfig
    mapping: dict = field(default_factory=dict)


def default_mapping(volts: bool = True) -> dict:
    """The mapping (as a dict) that matches :func:`write_lab_c3d`'s channels."""
    return {
        'units': 'auto', 'axes': {'x': '+X', 'y': '+Y', 'z': '+Z'},
        'segments': {'shank': {'from': 'RANK', 'to': 'RKNE'},
                     'thigh': {'from': 'RGTR', 'to': 'RKNE'},
                     'pelvis': {'from': 'RGTR', 'to': 'L1'},
                     'trunk': {'from': 'L1', 'to': 'RSHO'},
                     'upper_arm': {'from': 'RSHO', 'to': 'RELB'},
                     'forearm': {'from': 'RELB', 'to': ['HDL_R', 'HDL_L']}},
        'handle': ['HDL_R', 'HDL_L'],
        'forces': {
            'handle_fy': {'channel': 'HANDLE_F', 'scale': HANDLE_GAIN if volts else 1.0,
                          'offset': HANDLE_OFFSET_V if volts else 0.0, 'sign': -1},
            'handle_fz': {'channel': 'HANDLE_FZ', 'scale': 1.0, 'offset': 0.0, 'sign': 1},
            'seat_fz': {'channel': 'SEAT_FZ', 'scale': SEAT_GAIN if volts else 1.0,
                        'offset': SEAT_OFFSET_V if volts else 0.0, 'sign': 1}}}


def write_lab_c3d(path, *, strokes=3, rate_hz=100.0, analog_rate_hz=1000.0, units='mm',
                  lab_from_ergometer=None, marker_noise_m=0.0, force_noise_n=0.0,
                  dropouts=(), zero_dropouts=(), labels=None, seed=0, params=None,
                  first_frame=0):
    """Write a C3D of the synthetic motion; return its :class:`LabFile` truth.

    ``lab_from_ergometer`` (3, 3) rotates the ergometer frame into the lab's (p_lab = B p);
    ``dropouts`` are (marker, first frame, frames) written with residual -1 (NaN when read),
    ``zero_dropouts`` the same written as (0, 0, 0); ``labels`` renames markers.
    """
    p = params or paper_params()
    cfg = SynthConfig(strokes=strokes, params=p)
    rng = np.random.default_rng(seed)
    n = int(cfg.duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    q, qd, qdd = exact_state(t, cfg)
    pts = chain_state(q, qd, qdd, p).points
    names, xyz = [], []
    for name, k in MARKERS.items():
        names.append(name)
        xyz.append(pts[:, k] + [LATERAL[name], 0.0, 0.0])
    for name, side in (('HDL_R', 1.0), ('HDL_L', -1.0)):
        names.append(name)
        xyz.append(pts[:, 6] + [side * HANDLE_HALF_WIDTH, 0.0, 0.0])
    xyz = np.array(xyz) + rng.normal(0.0, marker_noise_m, (len(names), n, 3))  # (M, N, 3) m
    B = np.eye(3) if lab_from_ergometer is None else np.asarray(lab_from_ergometer)
    lab = xyz @ B.T / {'mm': 1e-3, 'm': 1.0}[units]
    points = np.ones((4, len(names), n))
    points[:3] = np.transpose(lab, (2, 0, 1))
    residuals = np.zeros((1, len(names), n))
    for marker, start, count in dropouts:
        residuals[0, names.index(marker), start:start + count] = -1.0
    for marker, start, count in zero_dropouts:
        points[:3, names.index(marker), start:start + count] = 0.0
    n_a = round(n * analog_rate_hz / rate_hz)
    ta = np.arange(n_a) / analog_rate_hz
    fy, fz = handle_force(ta, cfg)
    fs = seat_force(ta, cfg)
    noise = rng.normal(0.0, force_noise_n, (3, n_a))
    tension_v = (-fy + noise[0]) / HANDLE_GAIN + HANDLE_OFFSET_V
    seat_v = (fs + noise[2]) / SEAT_GAIN + SEAT_OFFSET_V

    c3d = ezc3d.c3d()
    c3d['parameters']['POINT']['RATE']['value'] = [rate_hz]
    c3d['parameters']['POINT']['LABELS']['value'] = list(labels or names)
    c3d['parameters']['POINT']['UNITS']['value'] = [units]
    c3d['data']['points'] = points
    c3d['data']['meta_points'] = {'residuals': residuals,
                                  'camera_masks': np.zeros((7, len(names), n), dtype=bool)}
    c3d['parameters']['ANALOG']['RATE']['value'] = [analog_rate_hz]
    c3d['parameters']['ANALOG']['LABELS']['value'] = ('HANDLE_F', 'HANDLE_FZ', 'SEAT_FZ')
    c3d['parameters']['ANALOG']['UNITS']['value'] = ('V', 'N', 'V')
    c3d['data']['analogs'] = np.stack([tension_v, fz + noise[1], seat_v])[None]
    if first_frame:
        c3d['header']['points']['first_frame'] = first_frame
    c3d.write(str(path))
    return LabFile(t, q, qd, qdd, ta, fy, fz, fs, cfg, default_mapping())
