r"""Yaftian's learned tip force and contact detection from motor signals (thesis, Ch. 4).

The regressors (SVR, random forest, AdaBoost, a fully connected network) map the motor
signals to the tip force magnitude, and the same four model kinds classify contact, from the
feature vector of Eq. 31,

.. math::

    X = (I, \dot I, L, \dot L), \qquad y = \|f_{tip}\| \quad (32), \qquad
    \text{contact} = \|f_{tip}\| > 1\ \text{mN} \quad (33)

with :math:`I` the motor current, :math:`L = r_p \theta` the tendon displacement read by the
motor encoder (Eq. 34) and the rates by finite differences at the 33 Hz sampling rate.

Training data. The thesis trains on 7495 samples recorded on its robot while palpating tissue
phantoms. Here :func:`palpation_data` makes such recordings with our PRB statics
(:class:`models.StaticsSolver`): each trial ramps the motor current (linear ramps of random
speed or manual-like steps, as in the thesis's protocol, Sec. 3.5.1), and the tip meets a
tissue phantom once the tension passes a random threshold; the phantom's force then grows with
the tension and saturates (a stiffening-then-yielding indentation, 0.1-0.25 N at most, the
thesis's range), pushing against the bend with a random friction part (axial share 0 to -0.28
of the lateral). Current noise 5 mA, encoder noise 1.7e-5 m (0.1 deg on the 10 mm pulley).
Every draw comes from the generator passed in, so a seed reproduces the data.

Hyper-parameters are the thesis's selected ones (Table 4.2) where they carry over: SVR with an
RBF kernel and C = 100; random forest with 200 trees, max_features "sqrt", max_depth 90;
AdaBoost with 170 estimators; the network with hidden layers (8, 64, 16, 16), ReLU, Adam,
learning rate 0.01. Choices the thesis leaves open: features are standardized (the thesis's
SVR gamma of 1e-4 is for its raw units, replaced by scikit-learn's "scale"); forces are fitted
in mN and the SVR's epsilon is 1 mN; the trees' and network's seeds come from ``seed``.

scikit-learn is an optional dependency (the ``baselines`` extra), imported on first use.
"""

from __future__ import annotations

import pickle
import time
from dataclasses import dataclass

import numpy as np

from models import Catheter, PointLoad, StaticsSolver, joint_strain, tendon_lengths

from ..exceptions import InputError, MissingDependencyError
from ._checks import MethodLimitError, array, positive
from .yaftian import MotorCurrentModel

__all__ = ["KINDS", "LearnedTipForce", "PalpationData", "palpation_data", "palpation_features"]

#: The four model kinds of the thesis.
KINDS = ("svr", "random_forest", "adaboost", "mlp")
#: Encoder noise of the tendon displacement: 0.1 deg on a 10 mm pulley [m].
ENCODER_STD = 1.7e-5
#: Contact threshold of Eq. 33 [N].
CONTACT_THRESHOLD = 1e-3


@dataclass(frozen=True)
class PalpationData:
    """Motor-signal samples with their true tip force.

    Attributes:
        features: (I [A], dI/dt [A/s], L [m], dL/dt [m/s]) per sample, (N, 4).
        forces: True tip force magnitude [N], (N,).
        trials: Index of the trial each sample belongs to, (N,) (split by trial, so that
            held-out samples are not neighbours of training samples).
    """

    features: np.ndarray
    forces: np.ndarray
    trials: np.ndarray

    @property
    def in_contact(self) -> np.ndarray:
        """Contact labels of Eq. 33, (N,) bool."""
        return self.forces > CONTACT_THRESHOLD

    def split(self, test_share: float = 0.2) -> tuple[PalpationData, PalpationData]:
        """(train, test) by trial: the last ``test_share`` of the trials are held out."""
        n = int(self.trials.max()) + 1
        cut = max(1, min(n - 1, round(n * (1.0 - test_share))))
        train = self.trials < cut
        return self._subset(train), self._subset(~train)

    def _subset(self, mask: np.ndarray) -> PalpationData:
        return PalpationData(self.features[mask], self.forces[mask], self.trials[mask])


def palpation_features(currents: object, displacements: object, rate: float) -> np.ndarray:
    """Feature vectors (I, dI/dt, L, dL/dt) of Eq. 31 from one recorded sequence.

    Args:
        currents: Motor current per sample [A], (N,), N >= 2.
        displacements: Tendon displacement per sample (Eq. 34) [m], (N,).
        rate: Sampling rate [Hz] (the thesis: 33 Hz).

    Returns:
        (N, 4); the rates are backward differences (the first sample repeats the second's).
    """
    i = array(currents, "currents", [None])
    if i.size < 2:
        raise InputError(f"currents: a rate needs at least 2 samples, got {i.size}")
    ell = array(displacements, "displacements", [i.size])
    hz = positive(rate, "rate")
    di = np.diff(i, prepend=i[0]) * hz
    dl = np.diff(ell, prepend=ell[0]) * hz
    di[0], dl[0] = di[1], dl[1]
    return np.column_stack([i, di, ell, dl])


def _trial_inputs(rng: np.random.Generator, motor: MotorCurrentModel, rate: float):  # noqa: ANN202
    """Current profile and tissue of one trial (see the module docstring)."""
    duration = rng.uniform(3.0, 8.0)  # [s]
    t = np.arange(int(duration * rate)) / rate
    peak = rng.uniform(0.5, 0.9)  # [A]
    if rng.random() < 0.5:
        current = peak * t / t[-1]  # linear ramp (slow or fast)
    else:
        steps = rng.integers(6, 18)  # manual increments
        current = peak * np.floor(steps * t / t[-1]) / steps
    tension = 2.0 * motor.motor_constant * current / motor.pulley_diameter
    threshold = rng.uniform(0.1, 0.8) * tension.max()  # [N]
    saturation = rng.uniform(0.1, 0.25)  # [N]
    gain = rng.uniform(0.2, 0.6)  # force per tension past the threshold [N/N]
    push = np.clip(tension - threshold, 0.0, None)
    force = saturation * np.tanh(gain * push / saturation)
    axial = rng.uniform(-0.28, 0.0)
    return current, tension, force, axial


def palpation_data(
    catheter: Catheter,
    n_trials: int,
    rng: np.random.Generator,
    *,
    rate: float = 33.0,
    motor: MotorCurrentModel | None = None,
    n_links: int = 20,
) -> PalpationData:
    """Simulated palpation recordings of a two-tendon planar catheter (module docstring).

    Args:
        catheter: The catheter (tendon 1 is pulled, tendon 2 slack, as in the thesis).
        n_trials: Number of trials (each 3-8 s at ``rate``).
        rng: Random generator: the seed reproduces the data.
        rate: Sampling rate [Hz].
        motor: Motor model of Eq. 27 (default: the thesis's constants).
        n_links: Links of the PRB chain used for the statics.

    Returns:
        The samples of all trials.
    """
    if not isinstance(catheter, Catheter):
        raise InputError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
    if catheter.n_tendons != 2:
        raise MethodLimitError(f"palpation_data: expected two tendons, got {catheter.n_tendons}")
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise InputError(f"n_trials: expected an integer >= 1, got {n_trials!r}")
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng: expected a numpy Generator, got {type(rng).__name__}")
    motor = MotorCurrentModel() if motor is None else motor
    hz = positive(rate, "rate")
    chain = catheter.discretize(n_links)
    solver = StaticsSolver(chain)
    rest = tendon_lengths(chain, np.zeros((chain.n_links, 3)))[0]
    features, forces, trials = [], [], []
    for trial in range(n_trials):
        current, tension, force, axial = _trial_inputs(rng, motor, hz)
        solver.reset()
        pulled = np.empty(len(current))
        for k, (T, F) in enumerate(zip(tension, force, strict=True)):
            direction = np.array([-1.0, 0.0, axial]) / np.hypot(1.0, axial)
            load = PointLoad(catheter.length, F * direction, follower=True)
            eq = solver.solve([T, 0.0], [load] if F > 0.0 else [])
            psi = joint_strain(eq.q.reshape(chain.n_links, chain.dof_per_joint), order=0)[0]
            pulled[k] = rest - tendon_lengths(chain, psi)[0]
        measured_i = np.maximum(current + rng.normal(scale=motor.current_std, size=current.size), 0)
        measured_l = pulled + rng.normal(scale=ENCODER_STD, size=pulled.size)
        features.append(palpation_features(measured_i, measured_l, hz))
        forces.append(force)
        trials.append(np.full(current.size, trial))
    return PalpationData(np.vstack(features), np.concatenate(forces), np.concatenate(trials))


def _sklearn():  # noqa: ANN202
    try:
        import sklearn  # noqa: F401
    except ImportError as error:
        raise MissingDependencyError(
            'the learned baselines need scikit-learn: pip install "catheter-observer[baselines]"'
        ) from error
    from sklearn import ensemble, neural_network, pipeline, preprocessing, svm

    return ensemble, neural_network, pipeline, preprocessing, svm


def _models(kind: str, seed: int):  # noqa: ANN202
    """(regressor, classifier) of one kind, the thesis's hyper-parameters (Table 4.2)."""
    ensemble, neural_network, pipeline, preprocessing, svm = _sklearn()
    if kind == "svr":
        pair = (svm.SVR(kernel="rbf", C=100.0, epsilon=1.0), svm.SVC(kernel="rbf", C=100.0))
    elif kind == "random_forest":
        options = {"n_estimators": 200, "max_features": "sqrt", "max_depth": 90}
        pair = (
            ensemble.RandomForestRegressor(random_state=seed, **options),
            ensemble.RandomForestClassifier(random_state=seed, **options),
        )
    elif kind == "adaboost":
        pair = (
            ensemble.AdaBoostRegressor(n_estimators=170, random_state=seed),
            ensemble.AdaBoostClassifier(n_estimators=170, random_state=seed),
        )
    else:
        options = {
            "hidden_layer_sizes": (8, 64, 16, 16),
            "activation": "relu",
            "solver": "adam",
            "learning_rate_init": 0.01,
            "max_iter": 500,
            "random_state": seed,
        }
        pair = (
            neural_network.MLPRegressor(**options),
            neural_network.MLPClassifier(**options),
        )
    return tuple(pipeline.make_pipeline(preprocessing.StandardScaler(), m) for m in pair)


class LearnedTipForce:
    """One of the thesis's learned models: a force regressor and a contact classifier.

    Args:
        kind: ``"svr"``, ``"random_forest"``, ``"adaboost"`` or ``"mlp"``.
        seed: Seed of the models' own randomness (trees, network initialization).

    Attributes:
        training_time: Process time of :meth:`fit` [s] (0 before).
        n_training_samples: Samples used by :meth:`fit`.
    """

    def __init__(self, kind: str, seed: int = 0) -> None:
        if kind not in KINDS:
            raise InputError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise InputError(f"seed: expected an integer, got {seed!r}")
        self.kind = kind
        self.seed = seed
        self._regressor, self._classifier = _models(kind, seed)
        self._fitted = False
        self.training_time = 0.0
        self.n_training_samples = 0

    def fit(self, data: PalpationData) -> LearnedTipForce:
        """Train both models on the samples; returns self."""
        if not isinstance(data, PalpationData):
            raise InputError(f"data: expected PalpationData, got {type(data).__name__}")
        labels = data.in_contact
        if labels.all() or not labels.any():
            raise InputError("data: the classifier needs samples with and without contact")
        start = time.process_time()
        self._regressor.fit(data.features, 1e3 * data.forces)  # in mN: epsilon = 1 mN
        self._classifier.fit(data.features, labels)
        self.training_time = time.process_time() - start
        self.n_training_samples = len(data.forces)
        self._fitted = True
        return self

    def _checked(self, features: object) -> np.ndarray:
        if not self._fitted:
            raise InputError(f"LearnedTipForce({self.kind!r}): call fit() before predicting")
        return array(features, "features", [None, 4])

    def predict_force(self, features: object) -> np.ndarray:
        """Tip force magnitudes [N] of feature vectors (I, dI/dt, L, dL/dt), (N, 4) -> (N,)."""
        return np.maximum(1e-3 * self._regressor.predict(self._checked(features)), 0.0)

    def predict_contact(self, features: object) -> np.ndarray:
        """Contact (True) or not of feature vectors, (N, 4) -> (N,) bool."""
        return self._classifier.predict(self._checked(features)).astype(bool)

    @property
    def model_bytes(self) -> int:
        """Size of both trained models, serialized in memory [bytes] (nothing is written)."""
        return len(pickle.dumps((self._regressor, self._classifier)))
