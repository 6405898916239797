"""The tracking environment's plant: the closed loop of Section 3.2 below the outer loop, one period per call.

Each control period is the flight loop of :mod:`quadctl.sim.pipeline` built for the vehicle
plant (:mod:`quadctl.sim.plants`) with the reference held, and the scenario's stages (sensors,
delay, rotors): the very loop of :func:`quadctl.sim.closed_loop.simulate_track` with the
policy's action in place of the outer loop's output, over the substeps k of one period
(t_k = k dt, k counted from the episode's start)::

    action -> [attitude controller] -> saturation -> [delay] -> [rotors] -> plant [wind, payload] -> checks

* attitude mode: the action gives o = (U1, phi_ref, theta_ref, psi_ref), held over the
  period (:func:`hold_action`); the attitude controller runs every ``fp.every`` steps on the
  measured attitude (its reference the angles of o, rate references zero), its command held
  in between;
* inputs mode: the action gives (U1, U2, U3, U4) directly, held over the period (no
  attitude controller);
* then as in the closed loop: saturation, control delay, rotors, one RK4 step of eqs.
  (9)-(19) with the wind of step k and the plant of the payload phase; the checks of the
  new sample (non-finite, Euler singularity, envelope: :mod:`quadctl.outcome`) and the
  flight metrics' accumulators (:data:`quadctl.metrics.flight.FLIGHT_METRICS`), carried
  from call to call, so that an episode's metrics are those a flight of the closed loop
  reports.

Sensor noise reaches the attitude controller at its calls (angles, then rates, from the
episode's noise generator); the policy's own measurement is the environment's observation,
so the loop measures no velocity (the scenario's velocity noise is the observation's).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quadctl.disturbances import Disturbances, SensorNoise
from quadctl.sim.flight_params import FlightParams
from quadctl.sim.pipeline import Loop, Setup, build
from quadctl.sim.stages import LoopState


def loop_disturbances(disturbances: Disturbances) -> Disturbances:
    """The scenario's disturbances as the plant's loop applies them: without velocity noise (module docstring)."""
    noise = disturbances.sensor_noise
    return dataclasses.replace(disturbances, sensor_noise=SensorNoise(angles=noise.angles, rates=noise.rates))


def plant_loop(fp: FlightParams, step: object, disturbances: Disturbances) -> Loop:
    """The loop of one control period for the flight record ``fp``, the attitude controller's step
    ``step`` (None in inputs mode) and the disturbances ``fp`` was built from."""
    return build(Setup("vehicle", "held", step, fp, disturbances))  # type: ignore[arg-type]


def hold_action(st: LoopState, command: np.ndarray, inputs: bool) -> None:
    """The period's command (4,) into the loop state: o = (U1, angle references) and the references, or,
    in inputs mode, the attitude inputs (U2, U3, U4) themselves with o's angles zero."""
    st.o[:] = command
    if inputs:
        st.u_att[:] = command[1:]
        st.o[1:] = 0.0
    else:
        st.ref9[:3] = command[1:]


__all__ = ["hold_action", "loop_disturbances", "plant_loop"]
