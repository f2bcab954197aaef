"""The published implementation's force terms for one scene, in a process of its own (pysocialforce brings numba's
LLVM, kept out of the test process that runs XLA): python -m tests.reference.pysocialforce_forces IN.npz OUT.npz.

IN holds pos, vel, goal (M, 2), speed0 (M,), obstacle (K, 2) points of one boundary, and the parameters tau,
step_time, v0, sigma, phi_deg, out_of_view, u0, wall_range. OUT holds pysocialforce's GoalAttractiveForce,
PedRepulsiveForce and SpaceRepulsiveForce (each with factor 1) as driving, pedestrians, walls (M, 2).

pysocialforce 1.1.2's PedPedPotential passes stateutils.desired_directions(state), a (directions, distances)
tuple, where it means the directions, and fails; the shim below hands it the directions and changes nothing else.
"""

import sys
from types import SimpleNamespace

import numpy as np
import pysocialforce as psf
from pysocialforce import forces, potentials
from pysocialforce.utils import stateutils

potentials.stateutils = SimpleNamespace(vec_diff=stateutils.vec_diff, speeds=stateutils.speeds,
                                        desired_directions=lambda state: stateutils.desired_directions(state)[0])


def main(src: str, dst: str) -> None:
    """Compute the three terms for the scene in src and write them to dst."""
    s = np.load(src)
    state = np.concatenate([s["pos"], s["vel"], s["goal"], np.full((len(s["pos"]), 1), float(s["tau"]))], axis=1)
    sim = psf.Simulator(state.copy(), obstacles=None)
    sim.env.obstacles = None
    sim.env._obstacles = [s["obstacle"]]  # one boundary as its points (the wall's nearest point is one of them)
    sim.peds.step_width = float(s["step_time"])
    sim.peds.initial_speeds = s["speed0"]
    cfg = {"goal_attractive_force": {"factor": 1.0},
           "ped_repulsive_force": {"factor": 1.0, "v0": float(s["v0"]), "sigma": float(s["sigma"]),
                                   "fov_phi": float(s["phi_deg"]), "fov_factor": float(s["out_of_view"])},
           "space_repulsive_force": {"factor": 1.0, "u0": float(s["u0"]), "r": float(s["wall_range"])}}
    sim.config.config.update(cfg)
    out = {}
    for name, force in (("driving", forces.GoalAttractiveForce()), ("pedestrians", forces.PedRepulsiveForce()),
                        ("walls", forces.SpaceRepulsiveForce())):
        force.init(sim, sim.config)
        out[name] = force.get_force()
    np.savez(dst, **out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
