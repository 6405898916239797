"""The plant ladder beyond the paper's model (issue 23): pure compiled dynamics, one rung per module.

1. The paper's 12-state Euler model, eqs. (1)-(19): :mod:`quadctl.model` (the default).
2. A singularity-free rigid body with the same forces and moments: :mod:`quadctl.plants.rigid_body`,
   13 states with a unit quaternion, the ZYX Euler and 12-state maps beside it
   (:mod:`quadctl.plants.quaternion`).
3. Rung 2 plus RotorPy's rotor aerodynamics (rotor drag, induced drag, parasitic drag, translational
   lift, blade flapping) on the four rotor speeds, with an optional first-order motor lag:
   :mod:`quadctl.plants.aero`; its map to RotorPy's conventions and parameters is
   :mod:`quadctl.plants.rotorpy_frames`.

Every rung uses the frames of :mod:`quadctl.model`: inertial Z down, body x forward, y right,
z down, thrust along -z of the body. Attitude quaternions are Hamilton quaternions **scalar first**,
q = (w, x, y, z), of the body-to-inertial rotation (the T_L of eq. 1), as in
:mod:`quadctl.controllers.px4`.

A flight chooses its rung with the ``plant`` setting (:mod:`quadctl.plants.ladder`); the flight loop's
plant stages of each rung, and the Euler view every rung gives the controllers, the metrics and the log,
are in :mod:`quadctl.sim.plants`.

Each rung's kernels are ``register_jitable`` functions that write into ``out`` and allocate nothing
(the ``*_held`` functions, with the signature the flight loop's plant slot binds,
:mod:`quadctl.sim.plants`), compiled ``*_kernel`` copies, and checked Python wrappers.
"""
