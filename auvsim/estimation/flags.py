"""The ``estimate/flags`` bits: what the estimator did at a step (recorded per step)."""

FLAG_GATED, FLAG_NOT_FINITE, FLAG_REPAIRED = 1, 2, 4
FLAG_REJECTED = FLAG_GATED | FLAG_NOT_FINITE  # the measurement was not used
ESTIMATOR_FLAGS = {
    FLAG_GATED: "measurement rejected by the innovation gate",
    FLAG_NOT_FINITE: "measurement not finite, rejected",
    FLAG_REPAIRED: "covariance repaired (not positive definite)",
}
