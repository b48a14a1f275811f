"""The offline terrain estimator: no network, the default when no API key is set.

* class: a multinomial logistic regression (scikit-learn) on colour and texture features of
  the RGB frame, trained on rendered frames of the 12 classes (``train_classifier``) and
  shipped as plain arrays (``perception/data/terrain_classifier.npz``, no pickle);
* slope and roughness: the plane fit of the depth frame's ground the feet are about to reach
  (``perception.ground.ground_ahead``, the near band), the roughness read as flatness with
  the class's rule (``sim.terrain.FLATNESS_M_PER_UNIT``) times the surface kind's gain
  (``roughness_gains``, fitted on the training frames with the classifier): a terrain's
  flatness is the peak-to-peak height of its whole roughness field, of which the near band of
  smooth noise shows about a third;
* friction: a camera cannot see it, so the middle of the class's range.

The measured values meet the class in ``perception.consistency.consistent`` before anything
is clamped: a measured slope that contradicts the classifier's class changes the class (to
the most probable one the slope fits), friction and flatness are then clamped into its
ranges and the slope stays as measured (``clamp=False`` keeps the classifier's class and the
measured slope and flatness unclamped).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from perception.consistency import consistent
from perception.ground import GroundFit, measure_ground
from rsg.contexts import EnvQuery, QuerySource
from rsg.paths import classifier_to_read
from sim.cameras import CameraFrame
from sim.files import atomic_path
from sim.terrain import ENV_CLASSES, FLATNESS_M_PER_UNIT, EnvClass, EnvParams

FEATURE_VERSION = 2  # bump when the model's arrays change: a stale file is refused
FEATURE_SIZE = (160, 120)  # frames are resized to this (width, height) first
GROUND_ROWS = 0.25  # the rows below this fraction of the height see the ground
HSV_BINS = (8, 4, 4)


def rgb_features(rgb: np.ndarray) -> np.ndarray:
    """[F] features of an RGB frame [H, W, 3] uint8: the square root of the normalised
    joint HSV histogram (8 x 4 x 4 bins) of the ground part, then the mean and spread of
    the grey level and of its Laplacian (texture), all in [0, 1]-ish units."""
    small = cv2.resize(np.ascontiguousarray(rgb), FEATURE_SIZE, interpolation=cv2.INTER_AREA)
    ground = small[int(GROUND_ROWS * small.shape[0]):]
    hsv = cv2.cvtColor(ground, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1, 2], None, list(HSV_BINS), [0, 180, 0, 256, 0, 256])
    hist = np.sqrt(hist.ravel() / max(hist.sum(), 1.0))
    grey = cv2.cvtColor(ground, cv2.COLOR_RGB2GRAY).astype(np.float64) / 255.0
    lap = np.abs(cv2.Laplacian(grey, cv2.CV_64F))
    return np.concatenate([hist, [grey.mean(), grey.std(), lap.mean(), lap.std()]])


def class_probabilities(features: np.ndarray, weights: dict[str, np.ndarray]) -> np.ndarray:
    """Softmax of the logistic regression: [N, F] features -> [N, C] probabilities,
    ``softmax(((x - mean) / scale) W^T + b)``."""
    z = ((features - weights["mean"]) / weights["scale"]) @ weights["coef"].T
    z = z + weights["intercept"]
    z -= z.max(axis=1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)


def flatness_from_roughness(cls: EnvClass, roughness_m: float, gain: float = 1.0) -> float:
    """The flatness figure of a measured peak-to-peak height: ``gain`` times the class's rule."""
    unit = FLATNESS_M_PER_UNIT["stairs" if cls.surface == "stairs" else "rough"]
    return gain * roughness_m / unit


def gain_through_origin(truth: np.ndarray, reading: np.ndarray) -> float:
    """The least-squares gain g of ``truth ~ g reading`` through the origin ([K] each):
    ``g = sum(t m) / sum(m^2)``."""
    return float(truth @ reading / (reading @ reading))


def roughness_gains(frames: Sequence[CameraFrame], params: Sequence[EnvParams]
                    ) -> dict[str, float]:
    """Per surface kind (flat ground has none), the ``gain_through_origin`` from the depth
    fit's reading (``flatness_from_roughness``, gain 1) to the instances' flatness, over its
    frames with a fit and a reading above zero."""
    pairs: dict[str, list[tuple[float, float]]] = {}
    for frame, p in zip(frames, params, strict=True):
        cls = p.resolved_class
        fit = measure_ground([frame], cls)
        if cls.surface != "flat" and fit is not None:
            reading = flatness_from_roughness(cls, fit.roughness_m)
            pairs.setdefault(cls.surface, []).append((p.flatness, reading))
    gains = {}
    for surface, rows in pairs.items():
        truth, reading = np.array(rows).T
        if reading.any():
            gains[surface] = gain_through_origin(truth, reading)
    return gains


def train_classifier(frames: Sequence[CameraFrame], params: Sequence[EnvParams], path: Path,
                     c: float = 1.0) -> float:
    """Fit the class model and the roughness gains on frames of class instances ``params``
    and write them to ``path`` atomically; returns the class model's training accuracy."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    labels = [p.resolved_class.name for p in params]
    x = np.stack([rgb_features(f.rgb) for f in frames])
    scaler = StandardScaler().fit(x)
    model = LogisticRegression(C=c, max_iter=5000).fit(scaler.transform(x), list(labels))
    scale = np.where(scaler.scale_ > 0, scaler.scale_, 1.0)
    weights = {"mean": scaler.mean_, "scale": scale, "coef": model.coef_,
               "intercept": model.intercept_, "classes": np.array(model.classes_, dtype=str),
               "feature_version": np.array(FEATURE_VERSION)}
    gains = roughness_gains(frames, params)
    weights |= {"gain_surfaces": np.array(list(gains), dtype=str),
                "gain_values": np.array(list(gains.values()))}
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **weights)
    return float(model.score(scaler.transform(x), list(labels)))


def load_classifier(path: Path | None = None) -> dict[str, np.ndarray]:
    """The class model's arrays (no pickle): ``path``, else the user's retrained one, else
    the shipped one (``rsg.paths.classifier_to_read``); errors say how to rebuild it."""
    path = path or classifier_to_read()
    if not path.is_file():
        raise FileNotFoundError(f"no terrain classifier at {path}; build it with "
                                "`rsg train perception`")
    with np.load(path, allow_pickle=False) as data:
        weights = {k: data[k] for k in data.files}
    if int(weights.get("feature_version", -1)) != FEATURE_VERSION:
        raise ValueError(f"{path} was made by another version of the model; rebuild it with "
                         "`rsg train perception`")
    unknown = set(weights["classes"].tolist()) - set(ENV_CLASSES)
    if unknown:
        raise ValueError(f"{path} knows classes the table does not: {sorted(unknown)}")
    return weights


class OfflineTerrainModel:
    """Frames -> ``EnvQuery`` with no network (see the module docstring)."""

    def __init__(self, path: Path | None = None, clamp: bool = True) -> None:
        self.weights = load_classifier(path)
        self.classes = self.weights["classes"].tolist()
        self.flatness_gains = dict(zip(self.weights["gain_surfaces"].tolist(),
                                       self.weights["gain_values"].tolist(), strict=True))
        self.clamp = clamp

    def classify(self, frames: Sequence[CameraFrame]) -> tuple[str, np.ndarray]:
        """The most likely class over the frames (summed log-probabilities) and the
        per-class probabilities of the frames together [C] (the normalised product of each
        frame's; one frame's own), in the order of ``self.classes``."""
        probs = class_probabilities(np.stack([rgb_features(f.rgb) for f in frames]),
                                    self.weights)
        log_p = np.log(np.maximum(probs, 1e-12)).sum(axis=0)
        together = np.exp(log_p - log_p.max())
        return self.classes[int(log_p.argmax())], together / together.sum()

    def perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery:
        """The query of the frames: the classifier's class, the measured slope and flatness;
        a class the slope contradicts is replaced by the most probable class it fits."""
        if not frames:
            raise ValueError("no frames to perceive")
        name, probs = self.classify(frames)
        cls = ENV_CLASSES[name]
        return query_from_ground(cls, measure_ground(list(frames), cls), "offline", self.clamp,
                                 probabilities=dict(zip(self.classes, probs.tolist(),
                                                        strict=True)),
                                 flatness_gains=self.flatness_gains)


def query_from_ground(cls: EnvClass, ground: GroundFit | None, source: QuerySource,
                      clamp: bool = True, friction: float | None = None,
                      corrections: Sequence[str] = (),
                      probabilities: Mapping[str, float] | None = None,
                      flatness_gains: Mapping[str, float] | None = None) -> EnvQuery:
    """The query of a class with the measured slope and flatness (the class's midpoints when
    nothing was measured; the roughness read with the class's surface's gain of
    ``flatness_gains``, 1 when it has none), friction given or the middle of the class's
    range; with ``clamp``
    made consistent (``perception.consistency.consistent``, given the classifier's
    ``probabilities`` when there are some) while the measured values are still unclamped,
    so a contradiction between them and the class can be seen."""
    notes = list(corrections)
    if ground is None:
        notes.append("no depth to measure: slope and flatness are the class's midpoints")
        slope, flatness = sum(cls.slope_rad) / 2, sum(cls.flatness) / 2
    else:
        slope = ground.slope_rad
        gain = (flatness_gains or {}).get(cls.surface, 1.0)
        flatness = flatness_from_roughness(cls, ground.roughness_m, gain)
    friction = sum(cls.friction) / 2 if friction is None else friction
    bounded = min(max(slope, -0.6), 0.6), min(max(flatness, 0.0), 30.0)  # an instance's bounds
    for field, value, kept in zip(("slope_rad", "flatness"), (slope, flatness), bounded,
                                  strict=True):
        if clamp and kept != value:
            notes.append(f"measured {field} {value:.4g} clamped to {kept:g} (physical bound)")
    query = EnvQuery(env_class=cls.name, friction=friction, flatness=bounded[1],
                     slope_rad=bounded[0], source=source, corrections=tuple(notes))
    return consistent(query, probabilities) if clamp else query
