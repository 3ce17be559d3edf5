"""The paper's velocity network (§2, §4): time, joint position and filtered current → velocity.

Two pieces:

* :class:`VelocityNet` — a scikit-learn-style estimator that trains the network the way MATLAB's
  ``fitrnet()`` does: one hidden layer of ReLU units, standardised inputs and output, full-batch
  L-BFGS on the mean squared error plus a small L2 (ridge) penalty on the weights, deterministic
  given ``seed``. Training uses torch (float64); nothing else does.
* :class:`NumpyMLP` — the frozen network for the control loop: plain numpy/Python arithmetic with
  the standardisation folded into the first and last layer, for scalar calls (one 10 ms cycle of
  one run) and for arrays (one cycle of N simulated runs at once). No autograd, no torch.

Units everywhere: inputs ``t_s`` [s] (time since run start), ``q_rad`` [rad] (joint position),
``i_filt_a`` [A] (40-point median-filtered joint current); output ``v_rad_s`` [rad/s].
"""

from __future__ import annotations

import inspect
import math
import numbers
from typing import Any

import numpy as np

INPUT_NAMES: tuple[str, ...] = ("t_s", "q_rad", "i_filt_a")
"""Feature order of ``X`` columns."""
INPUT_UNITS: tuple[str, ...] = ("s", "rad", "A")
"""Units of the ``X`` columns, in :data:`INPUT_NAMES` order."""
OUTPUT_NAME: str = "v_rad_s"
OUTPUT_UNIT: str = "rad/s"
N_FEATURES: int = len(INPUT_NAMES)

_STD_FLOOR = 1e-12
"""A standard deviation at or below this (relative to max(1, |mean|)) counts as zero."""


class NotFittedError(ValueError, AttributeError):
    """The estimator was used before :meth:`VelocityNet.fit`."""


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _check_X(X: Any, name: str = "X") -> np.ndarray:
    """``X`` as a finite float64 C-contiguous array of shape (n, 3); ValueError naming ``name``."""
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, shape (n, {N_FEATURES}): {exc}") from exc
    if arr.ndim != 2 or arr.shape[1] != N_FEATURES:
        raise ValueError(
            f"{name} must have shape (n, {N_FEATURES}) with columns {INPUT_NAMES}, "
            f"got shape {arr.shape}"
        )
    if arr.shape[0] == 0:
        raise ValueError(f"{name} has no rows")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        raise ValueError(f"{name} contains non-finite values (NaN/inf) in {bad} row(s)")
    return np.ascontiguousarray(arr)


def _check_y(y: Any, n: int, name: str = "y") -> np.ndarray:
    """``y`` as a finite float64 vector of length ``n``; (n, 1) is accepted and flattened."""
    try:
        arr = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, shape ({n},): {exc}") from exc
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D of length {n}, got shape {arr.shape}")
    if arr.shape[0] != n:
        raise ValueError(f"{name} has length {arr.shape[0]}, but X has {n} rows")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains non-finite values (NaN/inf)")
    return np.ascontiguousarray(arr)


def _safe_std(values: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Population std; (near-)zero entries become 1 so standardising never divides by zero."""
    std = np.asarray(values.std(axis=0), dtype=np.float64)
    floor = _STD_FLOOR * np.maximum(1.0, np.abs(mean))
    return np.where(std > floor, std, 1.0)


def _as_float_array(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=np.float64, copy=True)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains non-finite values")
    arr.setflags(write=False)
    return arr


# --------------------------------------------------------------------------------------------
# frozen numpy network
# --------------------------------------------------------------------------------------------


class NumpyMLP:
    """Frozen velocity network for inference: ``v = W2'·relu(W1'·x + b1') + b2'``.

    Built from the raw (standardised-space) parameters, exactly as stored by
    :class:`VelocityNet` and :mod:`app.nn.artefact`:

    * ``W1`` (h, 3), ``b1`` (h,) — hidden layer on standardised inputs ``(x − x_mean)/x_std``;
    * ``W2`` (1, h), ``b2`` (1,) — linear output, in standardised output units;
    * ``x_mean``, ``x_std`` (3,) in (s, rad, A); ``y_mean``, ``y_std`` (1,) in rad/s.

    At construction the standardisation is folded into the layers (``W1' = W1/x_std``,
    ``b1' = b1 − W1'·x_mean``, ``W2' = W2·y_std``, ``b2' = b2·y_std + y_mean``), so a call is
    two tiny affine maps and a ReLU. Instances are immutable (arrays are read-only).

    Non-finite inputs give NaN outputs (never an exception), so a control loop can detect them.
    """

    __slots__ = (
        "W1",
        "W2",
        "_b2f",
        "_rows",
        "_w1a",
        "_w2f",
        "b1",
        "b2",
        "x_mean",
        "x_std",
        "y_mean",
        "y_std",
    )

    def __init__(
        self,
        W1: np.ndarray,
        b1: np.ndarray,
        W2: np.ndarray,
        b2: np.ndarray,
        x_mean: np.ndarray,
        x_std: np.ndarray,
        y_mean: np.ndarray | float,
        y_std: np.ndarray | float,
    ) -> None:
        W1 = np.asarray(W1, dtype=np.float64)
        if W1.ndim != 2 or W1.shape[1] != N_FEATURES or W1.shape[0] < 1:
            raise ValueError(f"W1 must have shape (hidden_units, {N_FEATURES}), got {W1.shape}")
        h = W1.shape[0]
        self.W1 = _as_float_array(W1, "W1", (h, N_FEATURES))
        self.b1 = _as_float_array(b1, "b1", (h,))
        self.W2 = _as_float_array(np.reshape(W2, (1, -1)), "W2", (1, h))
        self.b2 = _as_float_array(np.reshape(b2, (1,)), "b2", (1,))
        self.x_mean = _as_float_array(x_mean, "x_mean", (N_FEATURES,))
        self.x_std = _as_float_array(x_std, "x_std", (N_FEATURES,))
        self.y_mean = _as_float_array(np.reshape(y_mean, (1,)), "y_mean", (1,))
        self.y_std = _as_float_array(np.reshape(y_std, (1,)), "y_std", (1,))
        if not (self.x_std > 0).all() or not (self.y_std > 0).all():
            raise ValueError("x_std and y_std must be strictly positive")

        w1f = self.W1 / self.x_std[None, :]  # (h, 3): weights per raw input unit
        b1f = self.b1 - w1f @ self.x_mean  # (h,)
        w2f = self.W2[0] * self.y_std[0]  # (h,): rad/s per hidden activation
        b2f = float(self.b2[0] * self.y_std[0] + self.y_mean[0])  # rad/s
        self._w1a = np.ascontiguousarray(np.column_stack((w1f, b1f)))  # (h, 4): [W1' | b1']
        self._w1a.setflags(write=False)
        self._w2f = w2f
        self._w2f.setflags(write=False)
        self._b2f = b2f
        # Python floats for the scalar path: per hidden unit (w_t, w_q, w_i, b, w_out).
        self._rows = tuple(
            zip(
                w1f[:, 0].tolist(),
                w1f[:, 1].tolist(),
                w1f[:, 2].tolist(),
                b1f.tolist(),
                w2f.tolist(),
                strict=True,
            )
        )

    @property
    def hidden_units(self) -> int:
        """Number of hidden ReLU units."""
        return int(self.W1.shape[0])

    def __repr__(self) -> str:
        return f"NumpyMLP(hidden_units={self.hidden_units})"

    def __call__(self, t_s: Any, q_rad: Any, i_filt_a: Any) -> Any:
        """Predicted joint velocity [rad/s] from time [s], position [rad], filtered current [A].

        Python/numpy scalars → ``float``. Arrays (any broadcastable shapes, typically (N,) for N
        simulated runs in one 10 ms cycle) → float64 ndarray of the broadcast shape.
        Non-finite inputs → NaN in the corresponding outputs.
        """
        if (
            isinstance(t_s, float | int)
            and isinstance(q_rad, float | int)
            and isinstance(i_filt_a, float | int)
        ):
            # Scalar path in plain Python floats: ~1 µs, far below numpy's per-call overhead.
            t, q, i = float(t_s), float(q_rad), float(i_filt_a)
            s = t + q + i
            if s - s != 0.0:  # NaN or ±inf somewhere (inf − inf is NaN)
                return math.nan
            v = self._b2f
            for wt, wq, wi, b, wo in self._rows:
                a = wt * t + wq * q + wi * i + b
                if a > 0.0:
                    v += wo * a
            return v
        ta, qa, ia = np.broadcast_arrays(
            np.asarray(t_s, dtype=np.float64),
            np.asarray(q_rad, dtype=np.float64),
            np.asarray(i_filt_a, dtype=np.float64),
        )
        shape = ta.shape
        XT = np.empty((N_FEATURES + 1, ta.size))  # rows t, q, i, 1 (bias folded into W1')
        XT[0] = ta.reshape(-1)
        XT[1] = qa.reshape(-1)
        XT[2] = ia.reshape(-1)
        XT[3] = 1.0
        if math.isfinite(float(XT[:N_FEATURES].sum())):  # cheap check: one reduction
            out = self._forward_t(XT)
        else:
            with np.errstate(invalid="ignore", over="ignore"):
                out = self._forward_t(XT)
            out[~np.isfinite(XT[:N_FEATURES]).all(axis=0)] = np.nan
        if not shape:
            return float(out[0])
        return out.reshape(shape)

    def _forward_t(self, XT: np.ndarray) -> np.ndarray:
        """Forward on augmented, transposed raw inputs XT (4, n) = rows (t, q, i, 1) → (n,)."""
        H = self._w1a @ XT  # (h, n)
        np.maximum(H, 0.0, out=H)
        out = self._w2f @ H
        out += self._b2f
        return out

    def _forward(self, X: np.ndarray) -> np.ndarray:
        """Batched forward on raw inputs X (n, 3) → (n,) rad/s, no validation."""
        XT = np.empty((N_FEATURES + 1, X.shape[0]))
        XT[:N_FEATURES] = X.T
        XT[N_FEATURES] = 1.0
        return self._forward_t(XT)

    def predict(self, X: Any) -> np.ndarray:
        """Velocity [rad/s], shape (n,), for ``X`` of shape (n, 3) = (t [s], q [rad], i [A]).

        Unlike :meth:`__call__`, ``X`` is validated: wrong shape or non-finite values raise
        ``ValueError``.
        """
        return self._forward(_check_X(X, "X"))

    def params(self) -> dict[str, np.ndarray]:
        """The raw parameters as (read-only) float64 arrays, keyed as in the model artefact."""
        return {
            "W1": self.W1,
            "b1": self.b1,
            "W2": self.W2,
            "b2": self.b2,
            "x_mean": self.x_mean,
            "x_std": self.x_std,
            "y_mean": self.y_mean,
            "y_std": self.y_std,
        }


# --------------------------------------------------------------------------------------------
# trainable estimator
# --------------------------------------------------------------------------------------------


class VelocityNet:
    """One-hidden-layer ReLU regression network, trained like MATLAB ``fitrnet()``.

    Inputs ``X`` (n, 3): time since run start [s], joint position [rad], median-filtered
    current [A]. Target ``y`` (n,): joint velocity [rad/s].

    Hyperparameters (stored untouched; validated in :meth:`fit`):

    * ``hidden_units`` — ReLU units in the hidden layer (paper: 10);
    * ``l2`` — ridge penalty strength on the weights (not biases), in standardised units, like
      fitrnet's ``Lambda``; objective = MSE(standardised) + l2·(‖W1‖² + ‖W2‖²);
    * ``max_iter`` — L-BFGS iteration limit (fitrnet ``IterationLimit``);
    * ``tol`` — stop when max |gradient| ≤ tol, objective ≤ tol, or max |step| ≤ tol (fitrnet's
      ``GradientTolerance``/``LossTolerance``/``StepTolerance``);
    * ``seed`` — initialisation seed (Glorot-uniform weights, zero biases, as fitrnet);
    * ``history_every`` — record the loss every this many iterations (and at the last one).

    Fitted attributes: ``x_mean_``, ``x_std_`` (3,) [s, rad, A]; ``y_mean_``, ``y_std_`` [rad/s];
    ``W1_`` (h, 3), ``b1_`` (h,), ``W2_`` (1, h), ``b2_`` (1,) float64 (standardised space);
    ``loss_history_`` training MSE [(rad/s)²] at the iterations ``history_iterations_``;
    ``val_loss_history_`` validation MSE [(rad/s)²] (None without validation data);
    ``n_iter_``; ``stop_reason_`` ("gradient", "loss", "step" or "max_iter");
    ``n_features_in_`` = 3.
    """

    def __init__(
        self,
        hidden_units: int = 10,
        l2: float = 1e-4,
        max_iter: int = 1000,
        tol: float = 1e-6,
        *,
        seed: int = 0,
        history_every: int = 1,
    ) -> None:
        self.hidden_units = hidden_units
        self.l2 = l2
        self.max_iter = max_iter
        self.tol = tol
        self.seed = seed
        self.history_every = history_every

    # -- scikit-learn estimator protocol ------------------------------------------------------

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyperparameters as a dict (scikit-learn protocol; ``deep`` is accepted and ignored)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> VelocityNet:
        """Set hyperparameters by name; returns ``self``. Unknown names raise ValueError."""
        valid = set(self._param_names())
        for name, value in params.items():
            if name not in valid:
                raise ValueError(f"invalid parameter {name!r} for VelocityNet")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"VelocityNet({args})"

    def _validate_hyperparameters(self) -> None:
        def is_int(v: Any) -> bool:
            return isinstance(v, numbers.Integral) and not isinstance(v, bool)

        def is_real(v: Any) -> bool:
            return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)

        if not is_int(self.hidden_units) or self.hidden_units < 1:
            raise ValueError(f"hidden_units must be an integer ≥ 1, got {self.hidden_units!r}")
        if not is_real(self.l2) or self.l2 < 0:
            raise ValueError(f"l2 must be a finite number ≥ 0, got {self.l2!r}")
        if not is_int(self.max_iter) or self.max_iter < 1:
            raise ValueError(f"max_iter must be an integer ≥ 1, got {self.max_iter!r}")
        if not is_real(self.tol) or self.tol < 0:
            raise ValueError(f"tol must be a finite number ≥ 0, got {self.tol!r}")
        if not is_int(self.seed) or self.seed < 0:
            raise ValueError(f"seed must be an integer ≥ 0, got {self.seed!r}")
        if not is_int(self.history_every) or self.history_every < 1:
            raise ValueError(f"history_every must be an integer ≥ 1, got {self.history_every!r}")

    def _check_fitted(self) -> None:
        if not hasattr(self, "W1_"):
            raise NotFittedError("this VelocityNet is not fitted yet; call fit(X, y) first")

    # -- training -----------------------------------------------------------------------------

    def fit(
        self,
        X: Any,
        y: Any,
        X_val: Any = None,
        y_val: Any = None,
    ) -> VelocityNet:
        """Train on ``X`` (n, 3) [s, rad, A] and ``y`` (n,) [rad/s]; returns ``self``.

        With ``X_val``/``y_val`` (both or neither) the validation MSE [(rad/s)²] is recorded
        alongside the training MSE at each recorded iteration (``val_loss_history_``), which is
        the MSE-vs-iteration curve of the paper's Fig. 8. Validation data never affect training.
        """
        self._validate_hyperparameters()
        X = _check_X(X, "X")
        y = _check_y(y, X.shape[0], "y")
        if X.shape[0] < 2:
            raise ValueError("X needs at least 2 rows to standardise")
        if (X_val is None) != (y_val is None):
            raise ValueError("X_val and y_val must be given together")
        has_val = X_val is not None
        if has_val:
            X_val = _check_X(X_val, "X_val")
            y_val = _check_y(y_val, X_val.shape[0], "y_val")

        x_mean = X.mean(axis=0)
        x_std = _safe_std(X, x_mean)
        y_mean = float(y.mean())
        y_std = float(_safe_std(y[:, None], np.array([y_mean]))[0])
        import torch  # training only: inference and every import of this module stay torch-free

        n_threads = torch.get_num_threads()
        torch.set_num_threads(1)  # tiny matmuls: threading only adds overhead (measured)
        try:
            result = self._train(X, y, X_val, y_val, x_mean, x_std, y_mean, y_std)
        finally:
            torch.set_num_threads(n_threads)

        W1, b1, W2, b2, hist_it, hist_train, hist_val, n_iter, reason = result
        self.x_mean_ = x_mean
        self.x_std_ = x_std
        self.y_mean_ = y_mean
        self.y_std_ = y_std
        self.W1_ = W1
        self.b1_ = b1
        self.W2_ = W2
        self.b2_ = b2
        self.history_iterations_ = hist_it
        self.loss_history_ = hist_train
        self.val_loss_history_ = hist_val if has_val else None
        self.n_iter_ = n_iter
        self.stop_reason_ = reason
        self.n_features_in_ = N_FEATURES
        return self

    def _train(
        self,
        X: np.ndarray,
        y: np.ndarray,
        X_val: np.ndarray | None,
        y_val: np.ndarray | None,
        x_mean: np.ndarray,
        x_std: np.ndarray,
        y_mean: float,
        y_std: float,
    ) -> tuple[Any, ...]:
        """Full-batch L-BFGS (strong Wolfe) on standardised data; one ``step`` per iteration."""
        import torch

        dt = torch.float64
        h = int(self.hidden_units)
        Z = torch.from_numpy((X - x_mean) / x_std)
        T = torch.from_numpy((y - y_mean) / y_std)
        Zv = Tv = None
        if X_val is not None and y_val is not None:
            Zv = torch.from_numpy((X_val - x_mean) / x_std)
            Tv = torch.from_numpy((y_val - y_mean) / y_std)

        gen = torch.Generator().manual_seed(int(self.seed))

        def glorot(fan_out: int, fan_in: int) -> torch.Tensor:
            limit = math.sqrt(6.0 / (fan_in + fan_out))
            return (torch.rand(fan_out, fan_in, generator=gen, dtype=dt) * 2.0 - 1.0) * limit

        W1 = glorot(h, N_FEATURES).requires_grad_(True)
        b1 = torch.zeros(h, dtype=dt, requires_grad=True)
        W2 = glorot(1, h).requires_grad_(True)
        b2 = torch.zeros(1, dtype=dt, requires_grad=True)
        params = [W1, b1, W2, b2]
        l2 = float(self.l2)
        tol = float(self.tol)
        scale = y_std * y_std  # standardised MSE → (rad/s)²

        def forward(Zin: torch.Tensor) -> torch.Tensor:
            return torch.relu(Zin @ W1.T + b1) @ W2[0] + b2[0]

        def objective() -> torch.Tensor:
            mse = torch.mean((forward(Z) - T) ** 2)
            if l2 > 0.0:
                mse = mse + l2 * (torch.sum(W1 * W1) + torch.sum(W2 * W2))
            return mse

        def closure() -> torch.Tensor:
            opt.zero_grad(set_to_none=False)
            loss = objective()
            loss.backward()
            return loss

        opt = torch.optim.LBFGS(
            params,
            lr=1.0,
            max_iter=1,  # one L-BFGS iteration per step(); curvature memory persists in state
            max_eval=1 + 25,  # 25 line-search evaluations, torch's strong-Wolfe default
            tolerance_grad=tol,
            tolerance_change=1e-12,  # our own fitrnet-like stopping rules below
            history_size=15,
            line_search_fn="strong_wolfe",
        )
        state = opt.state[params[0]]

        hist_it: list[int] = []
        hist_train: list[float] = []
        hist_val: list[float] = []

        def record(iteration: int) -> float:
            with torch.no_grad():
                train_mse = float(torch.mean((forward(Z) - T) ** 2)) * scale
                hist_it.append(iteration)
                hist_train.append(train_mse)
                if Zv is not None:
                    hist_val.append(float(torch.mean((forward(Zv) - Tv) ** 2)) * scale)
                obj = float(objective())
            if not math.isfinite(obj):
                raise FloatingPointError("VelocityNet training diverged (non-finite loss)")
            return obj

        n_iter = 0
        reason = "max_iter"
        every = int(self.history_every)
        while n_iter < self.max_iter:
            before = torch.cat([p.detach().reshape(-1) for p in params])
            iters_before = state.get("n_iter", 0)
            opt.step(closure)
            if state.get("n_iter", 0) == iters_before:
                reason = "gradient"  # step() found max|grad| ≤ tol and did nothing
                break
            n_iter += 1
            after = torch.cat([p.detach().reshape(-1) for p in params])
            if n_iter % every == 0:
                obj = record(n_iter)
            else:
                with torch.no_grad():
                    obj = float(objective())
            if obj <= tol:
                reason = "loss"
                break
            if float((after - before).abs().max()) <= tol:
                reason = "step"
                break
        if not hist_it or hist_it[-1] != n_iter:
            record(n_iter)  # always record the final state (iteration 0 if none ran)

        def np_(t: torch.Tensor) -> np.ndarray:
            return t.detach().numpy().astype(np.float64, copy=True)

        return (
            np_(W1),
            np_(b1),
            np_(W2),
            np_(b2),
            hist_it,
            hist_train,
            hist_val,
            n_iter,
            reason,
        )

    # -- inference ----------------------------------------------------------------------------

    def to_numpy(self) -> NumpyMLP:
        """The fitted network frozen as a :class:`NumpyMLP` for the control loop."""
        self._check_fitted()
        return NumpyMLP(
            self.W1_,
            self.b1_,
            self.W2_,
            self.b2_,
            self.x_mean_,
            self.x_std_,
            self.y_mean_,
            self.y_std_,
        )

    def predict(self, X: Any) -> np.ndarray:
        """Velocity [rad/s], shape (n,), for ``X`` (n, 3) [s, rad, A]; numpy forward pass."""
        self._check_fitted()
        X = _check_X(X, "X")
        return self.to_numpy()._forward(X)

    def torch_forward(self, X: Any) -> np.ndarray:
        """Reference forward pass with torch (unfolded standardisation), for verification only."""
        import torch

        self._check_fitted()
        X = _check_X(X, "X")
        with torch.no_grad():
            Z = (torch.from_numpy(X) - torch.from_numpy(self.x_mean_)) / torch.from_numpy(
                self.x_std_
            )
            H = torch.relu(Z @ torch.from_numpy(self.W1_).T + torch.from_numpy(self.b1_))
            o = H @ torch.from_numpy(self.W2_)[0] + torch.from_numpy(self.b2_)[0]
            return (o * self.y_std_ + self.y_mean_).numpy().astype(np.float64)

    def score(self, X: Any, y: Any) -> float:
        """Coefficient of determination R² of :meth:`predict` on (X, y)."""
        X = _check_X(X, "X")
        y = _check_y(y, X.shape[0], "y")
        return r2_score(y, self.predict(X))


def r2_score(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """R² = 1 − SS_res/SS_tot. Constant ``y_true``: 1.0 if predictions are exact, else 0.0."""
    y_true = np.asarray(y_true, dtype=np.float64)
    y_pred = np.asarray(y_pred, dtype=np.float64)
    ss_res = float(np.sum((y_true - y_pred) ** 2))
    ss_tot = float(np.sum((y_true - y_true.mean()) ** 2))
    if ss_tot == 0.0:
        return 1.0 if ss_res == 0.0 else 0.0
    return 1.0 - ss_res / ss_tot
