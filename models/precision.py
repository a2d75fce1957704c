"""Online precision learning: sigma_y from dF/dsigma_y = 0.

For a factor N(y; g(mu), sigma_y), dF/dsigma_y = -(y - g(mu))^2 / (2 sigma_y^2) + 1 / (2 sigma_y),
which is zero at sigma_y = (y - g(mu))^2. One sample is far too noisy, so the estimate is
the stationary point of F summed over recent ticks with exponential forgetting:
sigma_y = sum_k lambda^(t-k) (y_k - mu_k)^2 / sum_k lambda^(t-k). The forgetting factor
lambda sets the memory: about 1 / (1 - lambda) ticks (0.999 at 1 kHz: one second).
The estimate starts from the configured variance, weighted as one window of samples.

The model is rebuilt with the learned variances, and its descent rates are scaled by the
configured / learned curvature of each belief's error (``Controller._scaled_rates``): an
explicit gradient step is stable only while dt x rate x curvature stays below 2, and the
paper presets configure variance 1 where the encoders' noise variance is 1e-6, so with the
configured rates a learned variance would make the tick map cross spectral radius 1 (before
this scaling: 2.0 s into a Table I run for the AIC, 2.1-2.4 s for the u-AIC, 3.7 s on the
Panda). The AIC's action rate is scaled the same way (its curvature through dy/du = I is
Pi_y0 + Pi_y1). The learned variance is still held within a factor ``span`` of its
configuration (default 1e9, wide enough for the presets' 1e6) so that a sensor that stops
moving (a stuck encoder: zero error) cannot drive a precision to infinity.
"""

from __future__ import annotations

import numpy as np

from factorgraph_ai import DataError


class PrecisionLearner:
    """One sensor's variance estimate, with exponential forgetting (see the module docstring)."""

    #: the learned variance stays within [configured / span, configured * span]
    SPAN = 1e9

    def __init__(
        self, initial: np.ndarray, forgetting: float = 0.999, every: int = 100, span: float = SPAN
    ) -> None:
        if not 0.0 < forgetting < 1.0:
            raise DataError(f"precision learning: forgetting must be in (0, 1), got {forgetting!r}")
        if int(every) < 1:
            raise DataError(f"precision learning: every must be a positive number of ticks, got {every!r}")
        if not (isinstance(span, (int, float)) and np.isfinite(span) and span >= 1.0):
            raise DataError(f"precision learning: span must be a number >= 1, got {span!r}")
        self.span = float(span)
        self.configured = np.asarray(initial, dtype=float).copy()
        self.forgetting = float(forgetting)
        self.every = int(every)
        self.estimate = np.asarray(initial, dtype=float).copy()
        self.ticks = 0

    def update(self, squared_error: np.ndarray) -> bool:
        """Fold in one tick's squared prediction errors; True when the model should be rebuilt."""
        lam = self.forgetting
        self.estimate = lam * self.estimate + (1.0 - lam) * squared_error
        self.ticks += 1
        return self.ticks % self.every == 0

    def held(self) -> np.ndarray:
        """The estimate held to [configured / span, configured * span] (see the module docstring)."""
        return np.clip(self.estimate, self.configured / self.span, self.configured * self.span)


def make_learners(option: bool | dict, initial: dict) -> dict[str, PrecisionLearner] | None:
    """None, or one learner per sensor from ``learn_precision=True | dict(forgetting=, every=)``;
    an empty dict learns with the defaults (as True does), and anything but False, None, True or
    a dict (the text "yes", a number) is refused rather than read by its truthiness."""
    if option is None or option is False:
        return None
    if option is not True and not isinstance(option, dict):
        raise DataError(
            f"learn_precision is {option!r}; give True, False or a dict of forgetting=, every=, span="
        )
    kwargs = option if isinstance(option, dict) else {}
    unknown = set(kwargs) - {"forgetting", "every", "span"}
    if unknown:
        raise DataError(f"learn_precision takes forgetting=, every= and span=, not {sorted(unknown)}")
    return {name: PrecisionLearner(value, **kwargs) for name, value in initial.items()}
