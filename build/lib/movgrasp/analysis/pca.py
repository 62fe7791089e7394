"""Internal-representation analysis of policies (paper section V-B, Fig. 5; section V-F, Fig. 7).

The paper runs 9 patterns (3 belt speeds x 3 taught lanes, made by augmentation) through
a model, records its internal state at every step (LSTM state, [9 x T x 50]), compresses
all points to 3 principal components and reads the plot by eye. We do the same and add
two numbers the picture only suggests:

- the silhouette score of all state points grouped by speed and by lane (how well the
  groups separate in the full state space, -1..1), and
- the cross-validated accuracy of a linear probe decoding speed (or lane) from the state
  at each time step. With ``cv="grouped"`` the speed probe is trained on two lanes and
  tested on the third (and the lane probe on held-out speeds), so it measures whether
  speed is encoded the same way at every position, the property section V-B credits for
  the proposed method's success at untaught positions.

The functions here are pure: they take a states array ``[N, T, D]`` with per-sequence
labels and an optional validity mask ``[N, T]``; :mod:`movgrasp.analysis.states` collects
the states from checkpoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from movgrasp.errors import ConfigError, DataFormatError


@dataclass
class ProbeConfig:
    """Linear probe settings (``report.probe``)."""

    cv: str = "grouped"      # grouped: hold out one level of the other factor per fold; stratified: k-fold
    folds: int = 3           # folds for cv=stratified (capped at the smallest class size)
    classifier: str = "logistic"  # logistic (multinomial, L2) | ridge (one-vs-all, closed form)
    C: float = 1.0           # inverse L2 strength, as scikit-learn's C (ridge alpha = 1 / C)
    max_iter: int = 50       # Newton steps (logistic)
    seed: int = 0            # shuffling seed for cv=stratified
    max_silhouette_points: int = 5000  # subsample for the silhouette score above this many points


@dataclass
class PCAResult:
    """PCA of all valid state points."""

    projected: np.ndarray                 # float [N, T, k]; NaN at masked steps
    explained_variance_ratio: np.ndarray  # float [k]
    components: np.ndarray                # float [k, D]
    mean: np.ndarray                      # float [D]


def _check(states: np.ndarray, mask: np.ndarray | None, labels: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 3:
        raise DataFormatError(f"internal states must have shape [N, T, D], got {states.shape}")
    n, t, _ = states.shape
    mask = np.ones((n, t), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if mask.shape != (n, t):
        raise DataFormatError(f"state mask shape {mask.shape} does not match states {states.shape[:2]}")
    if labels is not None and len(labels) != n:
        raise DataFormatError(f"{len(labels)} labels for {n} state sequences")
    if not np.isfinite(states[mask]).all():
        raise DataFormatError("internal states contain NaN or inf at valid steps")
    return states, mask


def pca_states(states: np.ndarray, mask: np.ndarray | None = None, n_components: int = 3) -> PCAResult:
    """Fit PCA on every valid point of every sequence and project each trajectory (Fig. 5, step 3)."""
    from sklearn.decomposition import PCA

    states, mask = _check(states, mask)
    points = states[mask]
    k = min(n_components, points.shape[0], points.shape[1])
    if k < 1:
        raise DataFormatError(f"too few state points ({points.shape[0]}) for a PCA")
    pca = PCA(n_components=k, svd_solver="full").fit(points)
    projected = np.full(states.shape[:2] + (k,), np.nan)
    projected[mask] = pca.transform(points)
    return PCAResult(projected, pca.explained_variance_ratio_.copy(), pca.components_.copy(), pca.mean_.copy())


def silhouette_by(states: np.ndarray, labels, mask: np.ndarray | None = None, cfg: ProbeConfig | None = None) -> float:
    """Silhouette score of all valid state points, each labelled by its sequence's ``labels``.

    NaN when fewer than two groups are present.
    """
    from sklearn.metrics import silhouette_score

    cfg = cfg or ProbeConfig()
    labels = np.asarray(labels)
    states, mask = _check(states, mask, labels)
    point_labels = np.broadcast_to(labels[:, None], mask.shape)[mask]
    points = states[mask]
    if len(np.unique(point_labels)) < 2 or len(points) <= len(np.unique(point_labels)):
        return float("nan")
    sample = cfg.max_silhouette_points if len(points) > cfg.max_silhouette_points else None
    return float(silhouette_score(points, point_labels, sample_size=sample, random_state=cfg.seed))


def _splits(labels: np.ndarray, groups: np.ndarray | None, cfg: ProbeConfig):
    from sklearn.model_selection import LeaveOneGroupOut, StratifiedKFold

    if cfg.cv == "grouped":
        if groups is None:
            raise ConfigError("report.probe.cv=grouped needs groups (the other factor's labels)")
        if len(np.unique(groups)) < 2:
            return []
        return list(LeaveOneGroupOut().split(labels, labels, groups))
    if cfg.cv == "stratified":
        _, counts = np.unique(labels, return_counts=True)
        folds = int(min(cfg.folds, counts.min()))
        if folds < 2:
            return []
        return list(StratifiedKFold(folds, shuffle=True, random_state=cfg.seed).split(labels, labels))
    raise ConfigError(f"report.probe.cv must be 'grouped' or 'stratified', got {cfg.cv!r}")


def probe_accuracy(
    states: np.ndarray,
    labels,
    groups=None,
    mask: np.ndarray | None = None,
    cfg: ProbeConfig | None = None,
) -> np.ndarray:
    """Cross-validated accuracy of a linear probe (ridge or logistic classifier) at each time step.

    At step t the samples are the states of the sequences valid at t, the targets their
    ``labels``. Returns float [T]; NaN where fewer than two classes are valid or no split
    is possible. Under ``cv="grouped"`` each fold holds out one value of ``groups``.
    """
    cfg = cfg or ProbeConfig()
    if cfg.classifier not in ("logistic", "ridge"):
        raise ConfigError(f"report.probe.classifier must be 'logistic' or 'ridge', got {cfg.classifier!r}")
    if cfg.C <= 0:
        raise ConfigError(f"report.probe.C must be > 0, got {cfg.C}")
    states, mask = _check(states, mask, np.asarray(labels))
    # Class indices, so float labels (speed ratios) are treated as categories.
    labels = np.unique(np.asarray(labels), return_inverse=True)[1].reshape(-1)
    groups = None if groups is None else np.unique(np.asarray(groups), return_inverse=True)[1].reshape(-1)
    n, steps, _ = states.shape
    every_class = np.unique(labels)
    accuracy = np.full(steps, np.nan)
    for t in range(steps):
        valid = mask[:, t]
        y = labels[valid]
        # A probe is only comparable over time while every class is present.
        if len(np.unique(y)) != len(every_class) or len(every_class) < 2:
            continue
        x = states[valid, t, :]
        splits = _splits(y, None if groups is None else groups[valid], cfg)
        if not splits:
            continue
        correct = 0
        total = 0
        for train, test in splits:
            train_classes = np.unique(y[train])
            if len(train_classes) == 1:
                predicted = np.full(len(test), train_classes[0])
            elif cfg.classifier == "ridge":
                predicted = _ridge_predict(x[train], y[train], x[test], 1.0 / cfg.C, len(every_class))
            else:
                predicted = _logistic_predict(x[train], y[train], x[test], cfg.C, len(every_class), cfg.max_iter)
            correct += int((predicted == y[test]).sum())
            total += len(test)
        accuracy[t] = correct / total
    return accuracy


def _standardise(x_train: np.ndarray, x_test: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = x_train.mean(axis=0)
    std = x_train.std(axis=0)
    std[std < 1e-12] = 1.0
    return (x_train - mean) / std, (x_test - mean) / std


def _logistic_predict(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, C: float, n_classes: int,
                      max_iter: int) -> np.ndarray:
    """Multinomial logistic regression on standardised features, L2 on the weights (not the bias).

    Minimises ``mean cross-entropy + |W|^2 / (2 C n)`` (scikit-learn's ``LogisticRegression(C=C)``
    objective divided by ``C n``). The L2-optimal weights lie in the span of the centred
    training samples, so the problem is solved exactly in that (at most n-dimensional)
    subspace by damped Newton steps. Written out because the probe fits 3 folds x 2
    factors x T steps per policy on a handful of samples, where a library solver's
    per-fit overhead dominates.
    """
    a, b = _standardise(x_train, x_test)
    n = len(a)
    _, singular, vt = np.linalg.svd(a, full_matrices=False)
    basis = vt[singular > 1e-10 * max(singular.max(initial=0.0), 1e-300)]
    design = np.hstack([a @ basis.T, np.ones((n, 1))])          # [n, r + 1]
    test = np.hstack([b @ basis.T, np.ones((len(b), 1))])
    r1 = design.shape[1]
    onehot = np.zeros((n, n_classes))
    onehot[np.arange(n), y_train] = 1.0
    lam = 1.0 / (C * n)
    penalty = np.full(r1, lam)
    penalty[-1] = 1e-9  # bias: unpenalised (a tiny ridge removes the softmax's shift invariance)

    def loss_grad(weights: np.ndarray):
        logits = design @ weights
        logits -= logits.max(axis=1, keepdims=True)
        prob = np.exp(logits)
        prob /= prob.sum(axis=1, keepdims=True)
        loss = -np.mean(np.log(prob[np.arange(n), y_train] + 1e-300)) + 0.5 * np.sum(penalty[:, None] * weights ** 2)
        grad = design.T @ (prob - onehot) / n + penalty[:, None] * weights
        return loss, grad, prob

    weights = np.zeros((r1, n_classes))
    loss, grad, prob = loss_grad(weights)
    for _ in range(max_iter):
        if np.abs(grad).max() < 1e-10:
            break
        # Hessian H[(a,k),(b,l)] = sum_i x_ia x_ib (p_ik d_kl - p_ik p_il) / n + penalty.
        cov = np.einsum("ik,kl->ikl", prob, np.eye(n_classes)) - np.einsum("ik,il->ikl", prob, prob)
        hess = np.einsum("ia,ib,ikl->akbl", design, design, cov).reshape(r1 * n_classes, r1 * n_classes) / n
        hess += np.diag(np.repeat(penalty, n_classes))
        direction = -np.linalg.solve(hess, grad.reshape(-1)).reshape(r1, n_classes)
        step = 1.0
        while True:
            new_loss, new_grad, new_prob = loss_grad(weights + step * direction)
            if new_loss <= loss + 1e-4 * step * np.sum(grad * direction) or step < 1e-8:
                break
            step *= 0.5
        weights = weights + step * direction
        loss, grad, prob = new_loss, new_grad, new_prob
    return np.argmax(test @ weights, axis=1)


def _ridge_predict(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, alpha: float, n_classes: int) -> np.ndarray:
    """One-vs-all ridge classifier on standardised features (as sklearn's RidgeClassifier), in dual form.

    Closed form, so a probe at each of 140 steps costs milliseconds; with few samples and
    many state dimensions the dual ``(X Xᵀ + αI)⁻¹`` is the small system.
    """
    xt, xs = _standardise(x_train, x_test)
    targets = -np.ones((len(y_train), n_classes))
    targets[np.arange(len(y_train)), y_train] = 1.0
    offset = targets.mean(axis=0)
    gram = xt @ xt.T + alpha * np.eye(len(xt))
    weights = xt.T @ np.linalg.solve(gram, targets - offset)
    return np.argmax(xs @ weights + offset, axis=1)


def chance_level(labels) -> float:
    """Accuracy of always guessing the most frequent class."""
    _, counts = np.unique(np.asarray(labels), return_counts=True)
    return float(counts.max() / counts.sum())


@dataclass
class StateSummary:
    """The numbers beside one policy's PCA picture."""

    silhouette_speed: float
    silhouette_lane: float
    probe_speed: np.ndarray   # float [T]
    probe_lane: np.ndarray    # float [T]
    chance_speed: float
    chance_lane: float

    @property
    def mean_probe_speed(self) -> float:
        return float(np.nanmean(self.probe_speed)) if np.isfinite(self.probe_speed).any() else float("nan")

    @property
    def mean_probe_lane(self) -> float:
        return float(np.nanmean(self.probe_lane)) if np.isfinite(self.probe_lane).any() else float("nan")


def summarise_states(states: np.ndarray, speed, lane, mask: np.ndarray | None = None,
                     cfg: ProbeConfig | None = None) -> StateSummary:
    """Silhouette scores and probe curves for speed and lane (speed probe grouped by lane and vice versa)."""
    speed = np.asarray(speed)
    lane = np.asarray(lane)
    return StateSummary(
        silhouette_speed=silhouette_by(states, speed, mask, cfg),
        silhouette_lane=silhouette_by(states, lane, mask, cfg),
        probe_speed=probe_accuracy(states, speed, lane, mask, cfg),
        probe_lane=probe_accuracy(states, lane, speed, mask, cfg),
        chance_speed=chance_level(speed),
        chance_lane=chance_level(lane),
    )
