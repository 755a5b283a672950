"""The surrogates are real scikit-learn estimators: check_estimator, clone, fitted state."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.utils.estimator_checks import check_estimator

from app import surrogates

# Array-API inputs are not a goal of the surrogates; scikit-learn skips that check with a warning.
pytestmark = pytest.mark.filterwarnings("ignore::sklearn.exceptions.SkipTestWarning")

# The MLP is a float32 network: a batch's matrix products can differ from a sub-batch's in the
# last bits of float32 (1e-7 relative), the tolerance of this check; they do on this machine.
MLP_SKIPPED = {"check_methods_subset_invariance": "float32 net: a sub-batch's products differ in the last bits"}


@pytest.mark.parametrize("estimator", [surrogates.lasso(), surrogates.SubsampledSVR(max_train=300)],
                         ids=["lasso", "svr"])
def test_lasso_and_svr_pass_check_estimator(estimator):
    check_estimator(estimator)


@pytest.mark.slow
def test_the_mlp_passes_the_checks_that_apply_to_it():
    # Enough epochs for check_regressors_train's R² > 0.5 on its small problems.
    results = check_estimator(surrogates.TorchMLPRegressor(hidden=(16, 16), epochs=300, batch=64),
                              expected_failed_checks=MLP_SKIPPED, on_fail=None)
    failed = {r["check_name"] for r in results if r["status"] == "failed"}
    assert failed == set(), failed
    # Only the named checks may fail; whether they do depends on the machine's BLAS (xfail here).
    assert {r["check_name"] for r in results if r["status"] == "xfail"} <= set(MLP_SKIPPED)
    ran = {r["check_name"] for r in results if r["status"] == "passed"}
    assert len(ran) > 20 and "check_regressors_train" in ran and "check_fit_idempotent" in ran


@pytest.mark.parametrize("make", [surrogates.lasso, surrogates.SubsampledSVR, surrogates.mlp])
def test_every_surrogate_clones_refuses_to_predict_unfitted_and_fits_both_parts(make):
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (300, 3))
    Y = np.column_stack([10 + 3 * X[:, 0] - X[:, 1] ** 2, 5 * X[:, 2]])
    params = {"epochs": 60, "hidden": (16,)} if make is surrogates.mlp else {}
    est = make(**params)
    with pytest.raises(NotFittedError):
        est.predict(X)
    fitted = clone(est).fit(X, Y)
    assert fitted is not est and fitted.predict(X).shape == (300, 2)
    twin = clone(est)
    plain = lambda e: {k: v for k, v in e.get_params().items() if not hasattr(v, "get_params")}  # noqa: E731
    assert plain(twin) == plain(est) and len(plain(est)) >= 4
    with pytest.raises(NotFittedError):
        twin.predict(X)  # a clone has parameters, not fitted state
    resid = fitted.predict(X) - Y
    assert np.sqrt(np.mean(resid**2)) < 0.5 * Y.std()  # it learnt something of both parts
