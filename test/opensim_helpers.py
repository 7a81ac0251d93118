"""OpenSim 4.6 (pip ``opensim``, a test dependency) on the files of ``ergorow export-opensim``.

Two routes: :func:`solver_moments`, OpenSim's InverseDynamicsSolver in-process on given
q, qd, qdd (rad, s) with the exported model and ExternalLoads, and :func:`tool_moments`, the
file-based InverseDynamicsTool run on the exported setup as a lab would (it differentiates
the coordinates itself).
"""

import os
from pathlib import Path

import numpy as np

from ergorow_ros.lab.opensim_export import FILES, ID_OUTPUT, read_storage
from ergorow_ros.lab.opensim_model import COORDINATE_MAP, COORDINATES

# ``import opensim`` (4.6, Linux) prepends its folder to PATH and sets LD_LIBRARY_PATH to that
# PATH, which drops the ROS wheels' library directories for every process started afterwards
# (the node and replay tests' children then fail with "librcl_action.so: cannot open shared
# object file"). Its own libraries are found through their rpath when it is imported; both
# variables are put back as they were, so later child processes see the usual environment.
_SAVED = {name: os.environ.get(name) for name in ('LD_LIBRARY_PATH', 'PATH')}
import opensim as osim  # noqa: E402

for _name, _value in _SAVED.items():
    if _value is None:
        os.environ.pop(_name, None)
    else:
        os.environ[_name] = _value

osim.Logger.removeFileSink()          # no opensim.log in the working directory
osim.Logger.setLevelString('Warn')


def load_model(directory, loads=True):
    """The exported model, with the exported ExternalLoads added unless ``loads`` is False."""
    directory = Path(directory)
    model = osim.Model(str(directory / FILES['model']))
    if loads:
        model.addModelComponent(osim.ExternalLoads(str(directory / FILES['loads_xml']), True))
    state = model.initSystem()
    return model, state


def speed_order(model, state):
    """Position of each of COORDINATES in the state's u vector (mobility order)."""
    coords = [model.getCoordinateSet().get(name) for name in COORDINATES]
    for k, c in enumerate(coords):
        c.setSpeedValue(state, k + 1.0)
    order = [round(v) - 1 for v in state.getU().to_numpy()]
    return coords, order


def solver_moments(directory, time_s, q, qd, qdd, loads=True):
    """Generalised forces (N, 8) of COORDINATES from InverseDynamicsSolver at our q, qd, qdd."""
    model, state = load_model(directory, loads)
    coords, order = speed_order(model, state)
    solver = osim.InverseDynamicsSolver(model)
    M = COORDINATE_MAP
    qo, uo, ao = q @ M.T, qd @ M.T, qdd @ M.T
    out = np.empty((len(time_s), 8))
    for i, t in enumerate(time_s):
        state.setTime(float(t))
        for k, c in enumerate(coords):
            c.setValue(state, float(qo[i, k]), False)
            c.setSpeedValue(state, float(uo[i, k]))
        model.realizeVelocity(state)
        udot = osim.Vector(8, 0.0)
        for j, k in enumerate(order):
            udot.set(j, float(ao[i, k]))
        tau = solver.solve(state, udot).to_numpy()
        out[i, order] = tau
    return out


def tool_moments(directory):
    """Run the exported setup with InverseDynamicsTool in ``directory``.

    Returns the tool's generalised forces (n, 8) of COORDINATES at our sample times and our
    moments (n, 8) from ``ergorow_moments.sto``.
    """
    directory = Path(directory)
    cwd = os.getcwd()
    try:
        os.chdir(directory)       # OpenSim resolves the setup's relative paths from here
        assert osim.InverseDynamicsTool(FILES['setup']).run()
    finally:
        os.chdir(cwd)
    labels, data = read_storage(directory / ID_OUTPUT)
    ours_labels, ours = read_storage(directory / FILES['moments'])
    assert ours_labels[1:] == [f'{c}_moment' for c in COORDINATES]
    # the tool's rows are at the coordinates' times (ours among them, printed to 1e-8 s), or
    # on its own uniform grid when it low-passes (which may stop short of our ends by a
    # step; the ends are left out of every comparison): taken at ours by interpolation
    assert data[0, 0] <= ours[0, 0] + 0.02 and data[-1, 0] >= ours[-1, 0] - 0.02
    tool = np.stack([np.interp(ours[:, 0], data[:, 0], data[:, labels.index(f'{c}_moment')])
                     for c in COORDINATES], axis=1)
    return tool, ours[:, 1:]
