"""The ``[tune]`` sections of gain tuning (``jaxquad tune``): the optimiser's settings, the tuned gains'
bounds, the training and validation samples, the objective and the adversary of minimax tuning.

The defaults of the settings, of the objective and of the adversary are those of
``studies.tuning.Settings``, ``studies.tuning.Objective`` and ``studies.minimax.Adversary``.
"""

from __future__ import annotations

from jaxquad.config.files import OUTPUT_DIRS
from jaxquad.config.gain_keys import TUNABLE, declared, key_of
from jaxquad.config.keys import Key, dataclass_defaults, nonnegative, positive, seed
from jaxquad.controllers import qabc
from jaxquad.controllers.gain_spec import Gain
from jaxquad.math import smooth
from jaxquad.studies import minimax, tuning

__all__ = ["TUNE_SECTIONS"]

_SETTINGS = dataclass_defaults(tuning.Settings)
_OBJECTIVE = dataclass_defaults(tuning.Objective)
_ADVERSARY = dataclass_defaults(minimax.Adversary)


def _count(default, doc):
    return Key("int", default, "-", doc, low=1, open_low=False)


def _weight(name: str, unit: str, doc: str) -> Key:
    return nonnegative("float", _OBJECTIVE[name], unit, doc)


_TUNE = {
    "method": Key(
        "choice",
        _SETTINGS["method"],
        "-",
        "adam; line_search (gradient from gradient_samples, step sizes scored on every training sample in one "
        "batched call); lbfgs (L-BFGS direction, the same line search); cmaes; random (search); hybrid (CMA-ES "
        "for cmaes_fraction of the run, then line_search)",
        choices=tuning.METHODS,
    ),
    "iterations": _count(_SETTINGS["iterations"], "optimiser iterations (population methods: generations)"),
    "learning_rate": positive(
        _SETTINGS["learning_rate"], "-", "Adam's initial learning rate (in the unconstrained space), cosine-decayed"
    ),
    "final_fraction": nonnegative(
        "float",
        _SETTINGS["final_fraction"],
        "-",
        "learning rate at the end, as a fraction of the initial one",
        high=1.0,
    ),
    "clip_norm": positive(_SETTINGS["clip_norm"], "-", "gradients are clipped to this global norm"),
    "gradient": Key(
        "choice",
        _SETTINGS["gradient"],
        "-",
        f"gradient mode: forward (one jvp per tuned component), reverse, or forward for at most "
        f"{tuning.FORWARD_MAX} components",
        choices=("auto", "forward", "reverse"),
    ),
    "switching": Key(
        "choice",
        "tanh",
        "-",
        "smooth switching law flown while tuning (validation reports both it and controller.attitude.switching)",
        choices=tuple(kind for kind in smooth.SWITCHING_KINDS if kind != "sign"),
    ),
    "guard": Key(
        "choice",
        "smooth",
        "-",
        "singularity guard flown while tuning: smooth keeps w_d, its rate and the torque free of jumps "
        "(validation flies the scenario's own)",
        choices=qabc.GUARDS,
    ),
    "phi_start": Key(
        "float",
        _SETTINGS["phi_start"],
        "rad/s",
        "anneal phi geometrically from this to controller.attitude.phi over the iterations (default: no annealing)",
        low=0.0,
    ),
    "safeguard": Key(
        "bool",
        _SETTINGS["safeguard"],
        "-",
        "take back a step after which more training samples diverge, and halve "
        "the step size (stalls at a sample on the edge of divergence)",
    ),
    "starts": _count(
        _SETTINGS["starts"],
        "starting points optimised together in one batched call (gradient methods): the scenario's gains and "
        "starts - 1 draws around them, spread sigma in the unconstrained space; the best validated wins",
    ),
    "seed": seed(_SETTINGS["seed"], "PRNG seed of the extra starts and of the population methods' draws"),
    "sigma": positive(
        _SETTINGS["sigma"], "-", "spread of the extra starts and CMA-ES's initial step size, in the unconstrained space"
    ),
    "gradient_samples": _count(
        _SETTINGS["gradient_samples"],
        "line_search: training samples of each gradient, rotating through the batch (at least tune.train.samples: all)",
    ),
    "candidates": _count(
        _SETTINGS["candidates"], "line search: step sizes per iteration (powers of two of the last step), besides 0"
    ),
    "population": Key(
        "int",
        _SETTINGS["population"],
        "-",
        "cmaes, random: candidates per generation (default 4 + floor(3 ln n), n tuned components)",
        low=2,
        open_low=False,
    ),
    "cmaes_fraction": Key(
        "float",
        _SETTINGS["cmaes_fraction"],
        "-",
        "hybrid: fraction of the iterations (and of a time limit) spent on CMA-ES",
        low=0.0,
        high=0.99,
    ),
    "validate_every": _count(_SETTINGS["validate_every"], "iterations between two validations (and the last one)"),
    "checkpoint_every": _count(_SETTINGS["checkpoint_every"], "iterations between two checkpoints (and the last one)"),
    "dir": Key("str", OUTPUT_DIRS["tune"], "-", "output directory of `jaxquad tune`"),
    "diagnose": Key(
        "bool",
        False,
        "-",
        "before tuning, write diagnostics.json and diagnostics.png: the training loss along the first "
        "gradient and how well the per-sample gradients agree (studies.tuning.diagnostics)",
    ),
}


def _bound(section: str, gain: Gain) -> Key:
    """``[low, high]`` of a gain: inside the gain's own accepted range (tuning keeps the gain strictly
    between them, and a bound is >= 0: ``studies.tuning.check_bounds``), so the tuned gains always load."""
    key = key_of(gain)
    ratio = "" if gain.ratio is None else f" ({gain.key} = {'/'.join(part.key for part in gain.ratio)})"
    return Key(
        "vec2",
        None,
        key.unit,
        f"[low, high] of {section}.{gain.key}{ratio}, inside its range",
        low=max(0.0, key.low or 0.0),
        open_low=False,
        high=key.high,
        allow_inf=key.high is None,
    )


_BOUNDS = {name: _bound(section, declared(section, name)) for name, section in TUNABLE.items()}

_TRAIN = {
    "samples": _count(64, "training samples, drawn from the [montecarlo] distributions"),
    "seed": seed(1, "PRNG seed of the training samples"),
    "duration": positive(30.0, "s", "training horizon"),
    "dt": positive(None, "s", "integration step while training (default: integration.dt)"),
    "divergence_margin": Key(
        "float",
        1.0,
        "-",
        "training counts a sample as diverged past this fraction of the "
        "[divergence] bounds (a margin for the validation runs)",
        low=0.0,
        high=1.0,
    ),
}

_VALIDATION = {
    "samples": _count(256, "validation samples, drawn from the [montecarlo] distributions"),
    "seed": seed(2, "PRNG seed of the validation samples (must differ from tune.train.seed)"),
    "duration": positive(None, "s", "validation horizon (default: integration.duration)"),
}

_OBJECTIVE_KEYS = {
    "position": _weight("position", "1/m", "weight of the position RMS"),
    "attitude": _weight("attitude", "1/deg", "weight of the attitude RMS"),
    "transient": _weight(
        "transient", "1/m", "weight of the whole run's position RMS (with window = final: the transient)"
    ),
    "effort": _weight("effort", "1/(N m)", "weight of the torque RMS norm"),
    "chattering": _weight("chattering", "s/(N m)", "weight of the torque total variation per second"),
    "limits": _weight(
        "limits", "-", "weight of the fractions of time the guard and an actuator limit acted (counts: they jump)"
    ),
    "barrier": _weight(
        "barrier",
        "-",
        "weight of the smooth barriers relu(r - onset)^2/(1 - onset)^2 on the peak body rate and "
        "speed as fractions r of rate_limit and speed_limit (1 at the limit)",
    ),
    "barrier_onset": Key(
        "float",
        _OBJECTIVE["barrier_onset"],
        "-",
        "fraction of a limit where its barrier starts",
        low=0.0,
        open_low=False,
        high=0.99,
    ),
    "rotor_margin": _weight(
        "rotor_margin",
        "-",
        "weight of the smooth barrier relu(r - rotor_onset)^2/(1 - rotor_onset)^2 on the rotor-speed margin r, "
        "the power mean of order 8 over the run of each rotor's abs(2w - speed_max - speed_min)/(speed_max - "
        "speed_min) (0 midway between the limits, 1 at either; 0 without a rotor model)",
    ),
    "rotor_onset": Key(
        "float",
        _OBJECTIVE["rotor_onset"],
        "-",
        "rotor-speed margin where its barrier starts",
        low=0.0,
        open_low=False,
        high=0.99,
    ),
    "rate_limit": positive(
        _OBJECTIVE["rate_limit"], "rad/s", "body rate of the barrier's value 1 (default: the divergence bound)"
    ),
    "speed_limit": positive(
        _OBJECTIVE["speed_limit"], "m/s", "speed of the barrier's value 1 (default: the divergence bound)"
    ),
    "divergence": _weight("divergence", "-", "cost added by a diverged sample"),
    "window": Key(
        "choice",
        _OBJECTIVE["window"],
        "-",
        "score the whole run (a diverged sample always so) or only the final metrics window",
        choices=("run", "final"),
    ),
    "aggregate": Key(
        "choice",
        _OBJECTIVE["aggregate"],
        "-",
        "mean over the samples, or cvar: the mean of the worst 1 - alpha",
        choices=("mean", "cvar"),
    ),
    "alpha": nonnegative("float", _OBJECTIVE["alpha"], "-", "CVaR level, in [0, 1)", high=0.999),
}

_ADVERSARY_KEYS = {
    "rounds": nonnegative(
        "int",
        _ADVERSARY["rounds"],
        "-",
        "minimax tuning: rounds of a worst-case search ([worst_case]) against the current gains, then "
        "tune.iterations / rounds gain iterations on the training samples and the worst cases found so far "
        "(0: plain tuning)",
    ),
    "slots": _count(_ADVERSARY["slots"], "training samples that fly the worst cases found so far, shared among them"),
    "searches": _count(
        3,
        "fresh worst-case searches (seeds worst_case.seed + 0, 1, ...) of the default and the tuned gains after "
        "minimax tuning; the rounds' searches take the seeds after them",
    ),
}

TUNE_SECTIONS = {
    "tune": _TUNE,
    "tune.bounds": _BOUNDS,
    "tune.train": _TRAIN,
    "tune.validation": _VALIDATION,
    "tune.objective": _OBJECTIVE_KEYS,
    "tune.adversary": _ADVERSARY_KEYS,
}
