"""The two cascade laws wired by hand from their pieces, each with its own copy of QABC's outer loop, as
they were written before ``outer_loop.cascade`` made both: the reference that tests hold the
combinator's laws to, bit for bit (``tests/test_cascade.py``, ``tests/test_euler_fts.py``)."""

import dataclasses

import jax
import numpy as np

from jaxquad import trajectories
from jaxquad.config import scenario
from jaxquad.controllers import attitude_rates, cascade, euler_fts, feedforward, qabc, qasmc
from jaxquad.controllers.base import Controller, Diagnostics
from jaxquad.controllers.thrust_vector import limited_command, reference_motions, thrust_vector
from jaxquad.math import euler
from jaxquad.plant.dynamics import Command
from jaxquad.sim.rollout import Simulator

# adaptive mass, smooth guard and a turning yaw: every branch the outer loop has, besides the feed-forward
OVERRIDES = ["controller.position.gamma_m=0.5", "controller.position.guard='smooth'", "reference.yaw_rate=0.1"]


def _staged(vehicle, options, gains, command, y, ref, t, path=None):
    law = lambda y, r: qabc.virtual_control_at(gains, options.law, y, r)
    field = lambda y, command_aux, vel_err: qabc.nominal_rates(vehicle, gains, y, command_aux[0], vel_err)
    motions = reference_motions(ref, t)
    along, vel_err = feedforward.staged(law, command, field, y, motions, trajectories.yaw_derivatives(ref, t), path)
    return along, vel_err, motions[0].pos


def qabc_qasmc(vehicle, options: cascade.CascadeOptions) -> Controller:
    """QABC + QASMC, wired by hand."""
    opts = options.position

    def init(gains):
        return cascade.CascadeState(gains.position.psi_hat0, gains.attitude.Lambda_hat0, vehicle.mass)

    def step(gains, state, x, ref, t):
        y = (x.pos, x.vel, state.psi_hat, x.quat, x.omega)
        believed = qabc.believed_vehicle(opts, vehicle, state.mass_hat)
        if opts.feedforward == "staged":
            command = lambda a, yaw: limited_command(believed, opts, a, yaw, opts.attitude_command)
            path = lambda a, yaw: attitude_rates.desired_rates(believed, opts, a, yaw, opts.attitude_command)
            r, vel_err, pos_des = _staged(believed, opts, gains.position, command, y, ref, t, path)
            q_des, omega_des, omega_des_dot, thrust, guard = r.quat_des, r.omega_des, r.omega_des_dot, r.thrust, r.guard
        else:

            def outer(y, t):
                law = lambda r: qabc.virtual_control_at(gains.position, opts.law, y, r)
                target, vel_err = thrust_vector(believed, opts, law, ref, t, opts.attitude_command)
                return target.quat_des, (target.thrust, vel_err, target.pos_des, target.guard)

            field = qabc.nominal_field(outer, believed, gains.position)
            q_des, q_dot, q_ddot, (thrust, vel_err, pos_des, guard) = feedforward.along(outer, field, y, t)
            omega_des, omega_des_dot = feedforward.body_rates(q_des, q_dot, q_ddot)
        torque, Lambda_rate, s_bar = qasmc.attitude_torque(
            gains.attitude, options.attitude, vehicle.inertia, state.Lambda_hat, x.quat, x.omega, q_des, omega_des,
            omega_des_dot,
        )  # fmt: skip
        mass_rate = qabc.mass_hat_rate(
            opts, gains.position, state.mass_hat, vehicle.mass, thrust / believed.mass, vel_err, x.quat
        )
        rate = cascade.CascadeState(qabc.psi_hat_rate(gains.position, vel_err), Lambda_rate, mass_rate)
        diagnostics = Diagnostics(pos_des, q_des, omega_des, s_bar, guard)
        return Command(thrust=thrust, torque=torque), rate, diagnostics

    return Controller(init=init, step=step)


def euler_fts_law(vehicle, options: euler_fts.EulerFTSOptions) -> Controller:
    """QABC + Euler FTSMC, wired by hand."""
    opts = options.position
    angles = lambda vehicle, accel, yaw: euler_fts.EULER.attitude(vehicle, None, accel, yaw)

    def init(gains):
        return euler_fts.EulerFTSState(gains.position.psi_hat0, gains.attitude.k_hat0, vehicle.mass)

    def step(gains, state, x, ref, t):
        y = (x.pos, x.vel, state.psi_hat, x.quat, x.omega)
        believed = qabc.believed_vehicle(opts, vehicle, state.mass_hat)
        if opts.feedforward == "staged":

            def command(accel, yaw):
                _, (thrust, accel, guard) = limited_command(believed, opts, accel, yaw)
                return angles(believed, accel, yaw), (thrust, accel, guard)

            (eta, eta_dot, eta_ddot, (thrust, _, guard)), vel_err, pos_des = _staged(
                believed, opts, gains.position, command, y, ref, t
            )
        else:

            def outer(y, t):
                law = lambda r: qabc.virtual_control_at(gains.position, opts.law, y, r)
                target, vel_err = thrust_vector(believed, opts, law, ref, t)
                return angles(believed, target.accel, target.yaw), (
                    target.thrust,
                    vel_err,
                    target.pos_des,
                    target.guard,
                )

            field = qabc.nominal_field(outer, believed, gains.position)
            eta, eta_dot, eta_ddot, (thrust, vel_err, pos_des, guard) = feedforward.along(outer, field, y, t)
        torque, k_hat_rate, surface = euler_fts.attitude_torque(
            gains.attitude, options.switching, vehicle.inertia, state.k_hat, x.quat, x.omega, eta, eta_dot, eta_ddot
        )
        mass_rate = qabc.mass_hat_rate(
            opts, gains.position, state.mass_hat, vehicle.mass, thrust / believed.mass, vel_err, x.quat
        )
        rate = euler_fts.EulerFTSState(qabc.psi_hat_rate(gains.position, vel_err), k_hat_rate, mass_rate)
        diagnostics = Diagnostics(pos_des, euler.to_quaternion(eta), euler.body_rates(eta, eta_dot), surface, guard)
        return Command(thrust=thrust, torque=torque), rate, diagnostics

    return Controller(init=init, step=step)


def assert_same_trajectory(kind, law, by_hand):
    """A 0.1 s rollout of ``law(vehicle)`` and of ``by_hand(vehicle)`` (the same law wired by hand) for the
    nominal vehicle and the gains of the scenario of ``controller.kind = kind`` with ``OVERRIDES``: every
    logged array equal, bit for bit."""
    setup = scenario.build(scenario.load(overrides=[f"controller.kind='{kind}'", *OVERRIDES]), jax.numpy.float64)
    config = dataclasses.replace(setup.config, duration=0.1, metrics_window=0.05, settle_time=0.0)
    runs = [
        Simulator(make(setup.plant.vehicle), config).run(setup.gains, setup.plant, setup.reference, setup.x0)
        for make in (law, by_hand)
    ]
    assert jax.tree.structure(runs[0]) == jax.tree.structure(runs[1])
    mass_hat = np.asarray(runs[0].trajectory.estimates.mass_hat)
    assert np.any(mass_hat != float(setup.plant.vehicle.mass))  # m̂ adapts: the options reach the loop
    for ours, theirs in zip(*(jax.tree.leaves(run) for run in runs), strict=True):
        assert np.asarray(ours).dtype == np.asarray(theirs).dtype
        assert np.asarray(ours).tobytes() == np.asarray(theirs).tobytes()
