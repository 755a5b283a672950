"""The paper's three surrogates of the score (§III-C, Table I) as scikit-learn estimators.

Each maps normalised bases X (M, 3) in [-1, 1]³ (:func:`app.grid.normalise`) to the
K = 2 parts of the score, Y (M, 2) = (S_visited, S_unvisited), so that one fitted model
serves every α (:func:`app.scoring.combine`); a 1-D y (M,) works too and predicts 1-D.

- :func:`lasso`: scikit-learn's ``Lasso`` (paper: α = 0.5, on the raw scores).
- :class:`SubsampledSVR`: an RBF SVR per part on standardised parts, trained on a random
  subset (libsvm's cost is quadratic in the samples).
- :func:`mlp`: :class:`TorchMLPRegressor` (app/mlp.py's ReLU net) on standardised parts,
  through ``TransformedTargetRegressor``.

All three ``clone``; ``check_estimator`` passes for the LASSO and the SVR, and for the MLP
but for the checks tests/test_surrogates.py names, with why.
"""

from __future__ import annotations

import numpy as np
import torch
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.compose import TransformedTargetRegressor
from sklearn.linear_model import Lasso
from sklearn.multioutput import MultiOutputRegressor
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from sklearn.utils.validation import check_is_fitted, validate_data

from app import mlp as _mlp

PREDICT_CHUNK = 65_536  # samples per forward pass of the MLP (bounded memory on large grids)


def lasso(alpha: float = 0.5) -> Lasso:
    """The LASSO surrogate: multi-output natively, no target scaling (as in the paper)."""
    return Lasso(alpha=alpha, max_iter=10_000)


class SubsampledSVR(RegressorMixin, BaseEstimator):
    """RBF-kernel SVR, one per target column, on standardised targets and on a random subset
    of at most ``max_train`` samples.

    tol: libsvm's stopping tolerance, and max_train, chosen by measurement (both parts, the
    held-out RMSE of operator_a's left arm): libsvm's default 1e-3 on 2,000 samples took 6.2 s
    for 1.706, 1e-2 5.5 s for 1.708; 5e-2 on 1,800 samples takes 2.9 s for 1.78 (the subset size,
    not the tolerance, sets the RMSE: 1,500 samples gave 1.795 at 1e-2 and at 5e-2). Over the
    four sample operators' eight arms the RMSE is 1–5 % above 2,000 samples' at 1e-2, for a fit
    2–3× as fast (README, Table I).

    Fitted: ``model_`` (the TransformedTargetRegressor), ``n_features_in_``.
    """

    def __init__(self, C=100.0, epsilon=0.01, tol=5e-2, max_train=1_800, random_state=0):
        self.C, self.epsilon, self.tol, self.max_train, self.random_state = C, epsilon, tol, max_train, random_state

    def fit(self, X, y):
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True)
        if len(X) > self.max_train:
            idx = np.random.default_rng(self.random_state).choice(len(X), self.max_train, replace=False)
            X, y = X[idx], y[idx]
        svr = SVR(kernel="rbf", C=self.C, epsilon=self.epsilon, gamma="scale", tol=self.tol, cache_size=500)
        regressor = MultiOutputRegressor(svr) if y.ndim == 2 else svr
        self.model_ = TransformedTargetRegressor(regressor=regressor, transformer=StandardScaler()).fit(X, y)
        return self

    def predict(self, X):
        check_is_fitted(self)
        return self.model_.predict(validate_data(self, X, reset=False))

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


class TorchMLPRegressor(RegressorMixin, BaseEstimator):
    """Torch MLP (paper: hidden 48, 96, 192; MSE; Adam) with ReLU activations and one output
    per target column; targets as given (:func:`mlp` standardises them).

    The exact score steps wherever a representative pose crosses a joint limit; ReLU
    networks, being piecewise linear, follow those steps far better than smooth
    activations (held-out RMSE 0.86 against 1.60 with SiLU on operator_a's left arm).
    The paper trains 5,000 full-batch epochs at lr 1e-4 (held-out RMSE 1.52 on the same
    data, 106 s); we use mini-batches of 256 with a warmed-up, cosine-decayed lr from 1e-2:
    250 epochs of the two-output net reach 0.85 (left) and 1.19 (right) on operator_a, where
    300 epochs of a one-output net on the combined score reached 0.91 and 1.14.
    Deterministic for a given random_state.

    n_threads: torch's intra-op threads, set (process-wide) when fitting. Batches of 256
    through layers of ≤ 192 units gain nothing from more threads (1 and 2 threads train
    equally fast here), and the numba scoring kernels running beside the training
    already use every core, so the default 1 keeps the two from oversubscribing them.
    subprocess: train in a child process. Two arms' MLPs in two threads of one process hold
    each other up on the GIL (the training loop is many small calls, measured no faster
    than one after the other); in two processes they run in parallel.

    ``fit(X, y, progress=None, cancel=None)``: progress(fraction) every 10 epochs; cancel()
    returning True raises :class:`app.errors.Cancelled`. Fitted: ``net_`` (float32),
    ``n_features_in_``.
    """

    def __init__(self, hidden=(48, 96, 192), lr=1e-2, epochs=250, batch=256, random_state=0, n_threads=1,
                 subprocess=False):
        self.hidden, self.lr, self.epochs, self.batch = hidden, lr, epochs, batch
        self.random_state, self.n_threads, self.subprocess = random_state, n_threads, subprocess

    def fit(self, X, y, progress=None, cancel=None):
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True)
        Y = y.reshape(len(y), -1)
        params = dict(hidden=tuple(int(h) for h in self.hidden), lr=float(self.lr), epochs=int(self.epochs),
                      batch=int(self.batch), seed=int(self.random_state), n_threads=int(self.n_threads))
        fit = _mlp.fit_net_in_child if self.subprocess else _mlp.fit_net
        self.net_ = fit(X, Y, progress=progress, cancel=cancel, **params)
        self.one_target_ = y.ndim == 1
        return self

    def predict(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        out = np.empty((len(X), self.net_[-1].out_features))
        with torch.no_grad():
            for start in range(0, len(X), PREDICT_CHUNK):
                xb = torch.from_numpy(np.array(X[start : start + PREDICT_CHUNK], dtype=np.float32))
                out[start : start + PREDICT_CHUNK] = self.net_(xb).numpy()
        return out[:, 0] if self.one_target_ else out

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.non_deterministic = False
        return tags


def mlp(**params) -> TransformedTargetRegressor:
    """The MLP surrogate: a :class:`TorchMLPRegressor` (``params``) on standardised targets.
    Its ``fit`` passes progress= and cancel= on to the net's."""
    return TransformedTargetRegressor(regressor=TorchMLPRegressor(**params), transformer=StandardScaler())
