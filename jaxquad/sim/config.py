"""Static settings of a rollout: the time step, the loop (``MODES``) and the divergence bounds."""

from __future__ import annotations

from dataclasses import dataclass

from jaxquad.sim import metrics as metrics_lib

__all__ = ["MODES", "SimConfig"]

MODES = ("continuous", "sampled")


@dataclass(frozen=True)
class SimConfig:
    """Static settings of a rollout.

    Attributes:
        dt: plant integration step [s].
        duration: simulated time [s]; a multiple of the step.
        integrator: ``"rk4"`` or ``"euler"``.
        mode: ``"continuous"`` or ``"sampled"``.
        control_substeps: plant steps per control period in sampled mode (the attitude loop's period
            when the loops run apart).
        attitude_steps: attitude-loop periods per position-loop period in sampled mode (1: both loops
            at every control period; ``closed_loop``'s multi-rate step above 1).
        delay_steps: control periods (attitude-loop periods when the loops run apart) between a
            command's computation and its application (sampled mode; 0: none).
        mixer_smoothing: width of the smooth rotor mixer (``rotors.mix``; 0: the hard mixer).
        log_every: record every k-th step in the trajectory; 0 records none (metrics only).
        metrics_window: length of the final evaluation window [s].
        settle_time: start of the settled phase for the max position error [s].
        max_position_error: divergence bound on ‖p − p_d‖ [m].
        max_speed: divergence bound on ‖v‖ [m/s].
        max_rate: divergence bound on ‖ω‖ [rad/s].
    """

    dt: float = 1e-3
    duration: float = 100.0
    integrator: str = "rk4"
    mode: str = "continuous"
    control_substeps: int = 1
    attitude_steps: int = 1
    delay_steps: int = 0
    mixer_smoothing: float = 0.0
    log_every: int = 1
    metrics_window: float = 10.0
    settle_time: float = 20.0
    max_position_error: float = 100.0
    max_speed: float = 30.0
    max_rate: float = 15.0

    @property
    def step(self) -> float:
        """Length of one logged step (in sampled mode the control period, or the position loop's period
        when the loops run apart) [s]."""
        return self.dt * (self.control_substeps * self.attitude_steps if self.mode == "sampled" else 1)

    @property
    def n_steps(self) -> int:
        """Number of steps in the run."""
        return int(round(self.duration / self.step))

    @property
    def window(self) -> metrics_lib.MetricsWindow:
        """The static step indices of the metrics' window and settled phase."""
        n = self.n_steps
        return metrics_lib.MetricsWindow(
            n_steps=n,
            window_start=max(0, n - int(round(self.metrics_window / self.step))),
            settle_start=min(n, int(round(self.settle_time / self.step))),
            step=self.step,
        )
