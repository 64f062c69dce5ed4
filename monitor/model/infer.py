"""Onboard inference: an ONNX model with its metadata, run with onnxruntime (no torch).

A model is ``NAME.onnx`` plus a sidecar ``NAME.json``; the same JSON is embedded in the ONNX file
under the ``metadata_props`` key ``fdi_metadata`` (the embedded copy wins; the sidecar lets the
daemon pick a model without opening every file). Metadata keys (``ModelMeta``):

``format``, ``name``, ``version``, ``arch``, ``frame``, ``rotor_count``, ``rotor_channel``
("rpm"/"pwm"), ``rate_hz``, ``window``, ``feature_names``, ``norm_offset`` / ``norm_scale``
(per feature, fitted on training data only: ``z = (x - offset) / scale``), ``output_scale`` /
``output_offset`` (``severity = raw * scale + offset``), ``interval_z`` and ``interval_gain``
(the 90 % interval is ``severity +- z * gain * sigma``; ``gain`` is fitted on held-out flights),
``baseline_share`` (the training airframe's healthy rotor shares, see ``monitor.model.calibrate``),
``response_slope`` (the damage-response correction on a calibrated vehicle, ``Model.predict``;
0 = none; fitted on airframes apart from the test ones by ``fdi-train response``),
``data_manifest_hash``, ``git_commit``, ``created_utc``, ``metrics`` (headline figures),
``training`` (the split and its held-out flights, so ``fdi-train evaluate`` scores only those;
its ``config.calibrate_flights`` marks a model trained on windows calibrated by each flight's
in-flight baseline: ``ModelMeta.after_in_flight_baseline``, used only once that is learnt),
``alert_levels`` (optional: the alert rule's levels chosen for this model on its validation
flights by ``python -m training.alertlevels``, ``warning_severity`` and ``smooth_s`` and how they
were chosen; the daemon uses them unless its config says ``decision.from_model: false``,
``monitor.decision.DecisionConfig.for_model``), ``several_rotors`` (optional: the card of a
model trained on flights with one to three damaged rotors, which the daemon runs beside the
single-rotor model of its vehicle and whose estimates it publishes for a window where it reads
two or more rotors at ``level`` or above; ``level`` and how it was chosen,
``training.severallevel``), ``rotor_noise`` (optional: the rotor-channel step noise of the
model's training windows, ``training.noisedomain``; a window noisier than ``margin`` times its
``max`` is out of the model's domain, ``monitor.model.noise``), ``rate_noise`` (optional: the
body-rate step noise of its training flights, ``flight_max`` the largest flight median; a flight
whose median is above ``margin`` times it is out of the domain, ``monitor.model.noise``).

ONNX graph contract: input ``x`` (B, T, F) float32, normalised; outputs ``mean`` (B, R) and
optionally ``log_var`` (B, R), both in normalised target units.

``ShippedModels`` picks and caches the model for a (frame, rotor channel) from ``models/``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import onnxruntime as ort

from monitor.errors import FdiError, ModelError
from monitor.model.calibrate import Calibration

if TYPE_CHECKING:
    from monitor.pipeline.frames import Frame
    from monitor.pipeline.resample import RotorChannel

log = logging.getLogger(__name__)

F32 = npt.NDArray[np.float32]

METADATA_KEY = "fdi_metadata"
FORMAT_VERSION = 1
RATE_TOLERANCE = 1e-6  # relative
Z90 = 1.6448536269514722  # the normal quantile of a two-sided 90 % interval
MAX_SLOPE = 10.0  # |response_slope|
RESPONSE_GAIN_LIMITS = (0.5, 2.0)  # the response correction's factor is kept within these


def response_factor(slope: float, log_share: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The damage-response factor ``1 + slope * log_share`` within ``RESPONSE_GAIN_LIMITS``
    (``log_share``: log of a rotor's calibrated share over the training airframe's); a severity
    is divided by it (``Model.response_gain``, and ``training.response`` when it fits ``slope``)."""
    rel = np.asarray(log_share, dtype=np.float64)
    return np.clip(1.0 + slope * rel, *RESPONSE_GAIN_LIMITS)


_META_HEAD = ("format", "name", "version", "arch")  # ModelMeta.to_dict's first keys
_META_OPTIONAL = (
    "alert_levels",
    "several_rotors",
    "rotor_noise",
    "rate_noise",
)  # written only where the card has them


def _json_value(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, Mapping):
        return dict(value)
    return value


def _no_default(f: dataclasses.Field[Any]) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def _from_json(typ: Any, value: Any) -> Any:
    """A JSON value as the field type ``typ`` (str, int, float, tuple[X, ...], Mapping)."""
    origin = typing.get_origin(typ)
    if origin is tuple:
        item = typing.get_args(typ)[0]
        return tuple(item(v) for v in value)
    if origin is not None and issubclass(origin, Mapping):
        return dict(value)
    return typ(value)


@dataclass(frozen=True)
class ModelMeta:
    """The metadata every shipped model carries (see the module docstring)."""

    name: str
    frame: str
    rotor_count: int
    rotor_channel: str
    rate_hz: float
    window: int
    feature_names: tuple[str, ...]
    norm_offset: tuple[float, ...]
    norm_scale: tuple[float, ...]
    output_scale: float = 1.0
    output_offset: float = 0.0
    interval_z: float = Z90
    interval_gain: float = 1.0
    baseline_share: tuple[float, ...] = ()
    response_slope: float = 0.0
    version: str = "0"
    arch: str = ""
    data_manifest_hash: str = ""
    git_commit: str = ""
    created_utc: str = ""
    metrics: Mapping[str, Any] = field(default_factory=dict)
    training: Mapping[str, Any] = field(default_factory=dict)  # split, data folder, config
    format: int = FORMAT_VERSION
    # the flights the model was trained and validated on: name -> SHA-256 of its log (hex)
    train_flights: Mapping[str, str] = field(default_factory=dict)
    val_flights: Mapping[str, str] = field(default_factory=dict)
    # the alert rule's levels chosen on the validation flights (training.alertlevels), or empty
    alert_levels: Mapping[str, Any] = field(default_factory=dict)
    # a model for several damaged rotors: its gate level (training.severallevel), or empty
    several_rotors: Mapping[str, Any] = field(default_factory=dict)
    # the rotor-channel noise of the training windows (training.noisedomain), or empty
    rotor_noise: Mapping[str, Any] = field(default_factory=dict)
    # the body-rate noise of the training flights (training.noisedomain), or empty
    rate_noise: Mapping[str, Any] = field(default_factory=dict)

    @property
    def rotor_index(self) -> list[int]:
        return [self.feature_names.index(f"rotor{i + 1}") for i in range(self.rotor_count)]

    @property
    def after_in_flight_baseline(self) -> bool:
        """Trained on windows calibrated by each flight's in-flight baseline (``monitor.model.baseline``,
        ``calibrate_flights`` in its training config): it judges a flight only once its baseline
        is learnt, never on its own."""
        return bool(self._training_config().get("calibrate_flights"))

    @property
    def several_level(self) -> float | None:
        """A model for several damaged rotors: the level at which two or more of its estimates
        make the daemon publish its estimates; None for any other model."""
        level = self.several_rotors.get("level") if self.several_rotors else None
        return float(level) if isinstance(level, int | float) else None

    @property
    def noise_max(self) -> float | None:
        """The largest rotor-channel step noise of the training windows (``monitor.model.noise``);
        None where the card does not say."""
        peak = self.rotor_noise.get("max") if self.rotor_noise else None
        return float(peak) if isinstance(peak, int | float) else None

    @property
    def rate_noise_max(self) -> float | None:
        """The largest median body-rate step noise of a training flight, deg/s
        (``monitor.model.noise``); None where the card does not say."""
        peak = self.rate_noise.get("flight_max") if self.rate_noise else None
        return float(peak) if isinstance(peak, int | float) else None

    @property
    def role(self) -> str:
        """What the model is for: "" the vehicle's model, "after" the model for after the
        in-flight baseline, "several" the model for several damaged rotors."""
        if self.several_level is not None:
            return "several"
        return "after" if self.after_in_flight_baseline else ""

    @property
    def baseline_steady_states(self) -> int | None:
        """For a model for after the in-flight baseline: the steady states its training flights'
        baselines were learnt from (``baseline_steady_states`` of its training config), which the
        daemon's baseline learns from too; None where the card does not say."""
        n = self._training_config().get("baseline_steady_states")
        return int(n) if isinstance(n, int | float) and n >= 10 else None

    def _training_config(self) -> Mapping[str, Any]:
        """The training config recorded in the card (empty where there is none)."""
        config = self.training.get("config") if isinstance(self.training, Mapping) else None
        return config if isinstance(config, Mapping) else {}

    def to_dict(self) -> dict[str, Any]:
        """Every field, tuples as lists; ``format``, ``name``, ``version`` and ``arch`` first;
        ``alert_levels`` only where there are some."""
        names = [f.name for f in dataclasses.fields(self)]
        names = [n for n in names if n not in _META_OPTIONAL or getattr(self, n)]
        order = [*_META_HEAD, *(n for n in names if n not in _META_HEAD)]
        return {n: _json_value(getattr(self, n)) for n in order}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, sort_keys=False)

    @classmethod
    def from_dict(cls, data: Any, where: str = "model metadata") -> ModelMeta:
        """The metadata of a JSON object: each field converted to its declared type, a missing
        (or null) optional field at its default; unknown keys are ignored."""
        if not isinstance(data, dict):
            raise ModelError(f"{where}: expected a JSON object")
        fields = dataclasses.fields(cls)
        required = [f.name for f in fields if _no_default(f)]
        missing = [k for k in required if k not in data]
        if missing:
            raise ModelError(f"{where}: missing key(s) {', '.join(missing)}")
        if int(data.get("format", FORMAT_VERSION)) > FORMAT_VERSION:
            raise ModelError(f"{where}: format {data['format']} is newer than this monitor")
        hints = typing.get_type_hints(cls)
        kwargs: dict[str, Any] = {}
        try:
            for f in fields:
                value = data.get(f.name)
                if value is None and not _no_default(f):
                    continue  # the field's default
                kwargs[f.name] = _from_json(hints[f.name], value)
            meta = cls(**kwargs)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{where}: bad value ({exc})") from None
        meta._validate(where)
        return meta

    def _validate(self, where: str) -> None:
        n = len(self.feature_names)
        if self.rotor_channel not in ("rpm", "pwm"):
            raise ModelError(f"{where}: rotor_channel must be 'rpm' or 'pwm'")
        if len(self.norm_offset) != n or len(self.norm_scale) != n:
            raise ModelError(f"{where}: norm_offset/norm_scale must have {n} values")
        if not all(math.isfinite(s) and s > 0 for s in self.norm_scale):
            raise ModelError(f"{where}: norm_scale must be finite and positive")
        if self.window < 1 or self.rate_hz <= 0 or self.rotor_count < 1:
            raise ModelError(f"{where}: window, rate_hz and rotor_count must be positive")
        names = {f"rotor{i + 1}" for i in range(self.rotor_count)}
        if not names <= set(self.feature_names):
            raise ModelError(f"{where}: feature_names lack rotor1..rotor{self.rotor_count}")
        if self.baseline_share and len(self.baseline_share) != self.rotor_count:
            raise ModelError(f"{where}: baseline_share must have {self.rotor_count} values")
        if not (math.isfinite(self.response_slope) and abs(self.response_slope) <= MAX_SLOPE):
            raise ModelError(f"{where}: response_slope must be finite and within +-{MAX_SLOPE}")
        if self.rotor_noise:
            peak = self.noise_max
            if peak is None or not (math.isfinite(peak) and peak > 0):
                raise ModelError(f"{where}: rotor_noise.max must be a positive number")
        if self.rate_noise:
            peak = self.rate_noise_max
            if peak is None or not (math.isfinite(peak) and peak > 0):
                raise ModelError(f"{where}: rate_noise.flight_max must be a positive number")
        if self.several_rotors:
            level = self.several_level
            if level is None or not (0.0 < level < 1.0):
                raise ModelError(f"{where}: several_rotors.level must be a fraction in (0, 1)")
            if self.after_in_flight_baseline:
                raise ModelError(
                    f"{where}: a model for several damaged rotors reads the vehicle's windows, "
                    "not windows calibrated by the in-flight baseline"
                )


@dataclass(frozen=True)
class Prediction:
    """Per-rotor severity (fraction of blade span) and its nominal 90 % interval."""

    severity: F32  # (B, R)
    lo: F32  # (B, R)
    hi: F32  # (B, R)


def sidecar_path(onnx_path: str | Path) -> Path:
    return Path(onnx_path).with_suffix(".json")


def read_metadata(path: str | Path) -> ModelMeta:
    """The metadata of a model: the copy embedded in the ONNX file, else its sidecar JSON."""
    return Model.load(path).meta


def _parse_meta(p: Path, embedded: str | None) -> ModelMeta:
    side = sidecar_path(p)
    if embedded is not None:
        text, where = embedded, f"{p} (embedded metadata)"
    elif side.is_file():
        text, where = side.read_text(), str(side)
    else:
        raise ModelError(f"model {p} has no metadata (neither embedded nor {side.name})")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{where}: not valid JSON ({exc})") from None
    return ModelMeta.from_dict(data, where)


class Model:
    """An ONNX severity model ready to run; build with ``Model.load``."""

    def __init__(self, session: ort.InferenceSession, meta: ModelMeta, path: Path) -> None:
        self.session = session
        self.meta = meta
        self.path = path
        inputs = session.get_inputs()
        if len(inputs) != 1:
            raise ModelError(f"{path}: expected one input, the graph has {len(inputs)}")
        self._input = inputs[0].name
        outputs = [o.name for o in session.get_outputs()]
        if "mean" not in outputs:
            raise ModelError(f"{path}: the graph has no output named 'mean' ({outputs})")
        self._outputs = ["mean"] + (["log_var"] if "log_var" in outputs else [])
        self._offset = np.asarray(meta.norm_offset, dtype=np.float32)  # (F,)
        self._inv_scale = (1.0 / np.asarray(meta.norm_scale, dtype=np.float64)).astype(np.float32)
        self._rotor_index = meta.rotor_index

    @classmethod
    def load(
        cls,
        path: str | Path,
        threads: int = 1,
    ) -> Model:
        """Open ``path`` with onnxruntime on ``threads`` intra-op threads (1: the daemon must not
        steal the companion computer's cores)."""
        p = Path(path)
        if not p.is_file():
            raise ModelError(f"model file {p} not found")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.log_severity_level = 3
        try:
            session = ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own types for a corrupt file
            raise ModelError(f"model file {p}: not a readable ONNX model ({exc})") from None
        embedded = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
        return cls(session, _parse_meta(p, embedded), p)

    # --- compatibility ---------------------------------------------------------------------
    def check_compatible(
        self,
        frame_name: str,
        rotor_channel: str,
        rate_hz: float,
        feature_names: Sequence[str] | None = None,
    ) -> None:
        """Raise ``ModelError`` unless the data (frame, rotor channel kind, rate, features) is what
        this model was trained on."""
        m = self.meta
        problems = []
        if frame_name != m.frame:
            problems.append(f"frame is {frame_name!r}, the model is for {m.frame!r}")
        if rotor_channel != m.rotor_channel:
            problems.append(
                f"rotor channel is {rotor_channel!r}, the model needs {m.rotor_channel!r}"
            )
        if abs(float(rate_hz) - m.rate_hz) > RATE_TOLERANCE * m.rate_hz:
            problems.append(f"rate is {rate_hz:g} Hz, the model needs {m.rate_hz:g} Hz")
        if feature_names is not None and tuple(feature_names) != m.feature_names:
            problems.append(
                f"features are {','.join(feature_names)}, the model needs "
                f"{','.join(m.feature_names)}"
            )
        if problems:
            raise ModelError(
                f"model {m.name} ({self.path.name}) does not fit: " + "; ".join(problems)
            )

    def check_calibration(self, calibration: Calibration | None) -> None:
        """Raise unless ``calibration`` (in this model's rotor order) fits this model. The model
        holds no calibration: one ``Model`` serves every caller (``ShippedModels`` caches it), and
        each passes its vehicle's calibration to ``predict``."""
        if calibration is not None:
            calibration.check(self.meta.frame, self.meta.rotor_channel)
            if calibration.rotor_count != self.meta.rotor_count:
                raise ModelError(
                    f"calibration has {calibration.rotor_count} rotors, "
                    f"the model {self.meta.rotor_count}"
                )

    def response_gain(self, calibration: Calibration | None) -> F32 | None:
        """Per rotor (R,): how much more (> 1) or less severity this model reads per point of
        damage on the calibrated vehicle than on its training airframe; ``None`` without a
        calibration or a ``response_slope``.

        The baseline calibration maps a vehicle's healthy rotor shares onto the training
        airframe's, but not its response to damage: a rotor that runs above its share (the CG is
        near it, or its propeller is weaker) gains less share per point of damage than the
        training airframe's rotors, one below its share gains more (docs/evaluation.md, (f)).
        The factor is ``response_factor(response_slope, log(share_r / baseline_share_r))``;
        ``predict`` divides the severity and its interval by it."""
        m = self.meta
        if calibration is None or m.response_slope == 0.0:
            return None
        ref = np.asarray(m.baseline_share or [1.0] * m.rotor_count, dtype=np.float64)
        rel = np.log(np.asarray(calibration.share, dtype=np.float64) / ref)
        return response_factor(m.response_slope, rel).astype(np.float32)

    # --- inference -------------------------------------------------------------------------
    def normalise(
        self, x: npt.NDArray[np.floating[Any]], calibration: Calibration | None = None
    ) -> F32:
        """Raw windows (B, T, F) -> the network's input: calibration, then normalisation."""
        m = self.meta
        if x.ndim != 3 or x.shape[1] != m.window or x.shape[2] != len(m.feature_names):
            raise ModelError(
                f"windows of shape {tuple(x.shape)}; the model needs (B, {m.window}, "
                f"{len(m.feature_names)})"
            )
        if calibration is not None:
            x = calibration.apply(x, self._rotor_index, m.baseline_share or None)
        z: F32 = (np.asarray(x, dtype=np.float32) - self._offset) * self._inv_scale
        return z

    def run_raw(self, z: F32) -> tuple[F32, F32 | None]:
        """Run the graph on normalised input; return (mean, log_var or None), network units."""
        outs = self.session.run(self._outputs, {self._input: np.ascontiguousarray(z)})
        mean = np.asarray(outs[0], dtype=np.float32)
        log_var = np.asarray(outs[1], dtype=np.float32) if len(outs) > 1 else None
        return mean, log_var

    def predict(
        self,
        x: npt.NDArray[np.floating[Any]],
        batch: int = 1024,
        calibration: Calibration | None = None,
    ) -> Prediction:
        """Raw windows (B, T, F) float32, from ``monitor.pipeline.window`` -> per-rotor severity and its
        90 % interval as fractions, clipped to [0, 1]. ``calibration``: the airframe's healthy
        baseline in this model's rotor order (``check_calibration``), applied first; with it the
        severity is corrected for the vehicle's damage response (``response_gain``)."""
        m = self.meta
        self.check_calibration(calibration)
        sev_parts: list[F32] = []
        half_parts: list[F32] = []
        for start in range(0, max(int(x.shape[0]), 1), batch):
            z = self.normalise(x[start : start + batch], calibration)
            if z.shape[0] == 0:
                break
            mean, log_var = self.run_raw(z)
            sev_parts.append((mean * m.output_scale + m.output_offset).astype(np.float32))
            if log_var is None:
                half_parts.append(np.zeros_like(mean))
            else:
                sigma = np.exp(0.5 * np.clip(log_var, -30.0, 30.0)) * abs(m.output_scale)
                half_parts.append((m.interval_z * m.interval_gain * sigma).astype(np.float32))
        r = m.rotor_count
        sev = np.concatenate(sev_parts) if sev_parts else np.zeros((0, r), np.float32)
        half = np.concatenate(half_parts) if half_parts else np.zeros((0, r), np.float32)
        gain = self.response_gain(calibration)
        if gain is not None:
            sev, half = sev / gain, half / gain
        return Prediction(
            severity=np.clip(sev, 0.0, 1.0),
            lo=np.clip(sev - half, 0.0, 1.0),
            hi=np.clip(sev + half, 0.0, 1.0),
        )


def find_model(
    models_dir: str | Path,
    frame: str,
    rotor_channel: str,
    rate_hz: float | None = None,
    role: str = "",
) -> Path:
    """The ``.onnx`` in ``models_dir`` whose sidecar metadata fits the stream (newest name last
    in sort order wins), of the role asked for (``ModelMeta.role``: "" the vehicle's model,
    "after" the model for after the in-flight baseline is learnt, "several" the model for several
    damaged rotors); ``ModelError`` when none fits."""
    d = Path(models_dir)
    fits: list[Path] = []
    for side in sorted(d.glob("*.json")):
        onnx_path = side.with_suffix(".onnx")
        if not onnx_path.is_file():
            continue
        try:
            meta = ModelMeta.from_dict(json.loads(side.read_text()), str(side))
        except (ModelError, json.JSONDecodeError) as exc:
            log.warning("skipping %s: %s", side, exc)
            continue
        if meta.frame != frame or meta.rotor_channel != rotor_channel:
            continue
        if meta.role != role:
            continue
        if rate_hz is not None and abs(meta.rate_hz - rate_hz) > RATE_TOLERANCE * meta.rate_hz:
            continue
        fits.append(onnx_path)
    if not fits:
        raise ModelError(
            f"no model{ROLE_WORDS[role]} in {d} for frame {frame!r} with rotor channel "
            f"{rotor_channel!r}"
        )
    return fits[-1]


ROLE_WORDS = {
    "": "",
    "after": " for after the in-flight baseline",
    "several": " for several rotors",
}


PROJECT_MODELS = Path(__file__).resolve().parents[2] / "models"
# the models for vehicles noisier than the shipped models' training flights (monitor.model.noise):
# trained on the realistic simulator
PROJECT_NOISY_MODELS = PROJECT_MODELS / "realistic"
NOISY_OFF = "off"  # model.noisy_models_dir: no models for noisy vehicles


class ShippedModels:
    """``--model`` when given, else the shipped model that fits (frame, rotor channel), opened
    once and kept; ``in_flight(frame, channel)`` likewise the model for after the in-flight
    baseline is learnt (``model.in_flight_path``, else a shipped one: ``None`` where there is
    none), and ``several(frame, channel)`` the model for several damaged rotors
    (``model.several_path``, else a shipped one; ``None`` where there is none, or where
    ``model.several_path`` is "off"). ``preload()`` opens the candidates ahead (the daemon runs it in a thread at start, so
    choosing a model later never blocks the event loop on file reading)."""

    def __init__(
        self, model_path: str, models_dir: str, in_flight_path: str = "", several_path: str = ""
    ) -> None:
        self.model_path = model_path
        self.in_flight_path = in_flight_path
        self.several_path = several_path
        self.models_dir = Path(models_dir) if models_dir else PROJECT_MODELS
        self._cache: dict[Path, Model] = {}
        # (frame, rotor channel, ModelMeta.role) -> preloaded
        self._by_kind: dict[tuple[str, str, str], Path] = {}
        self._preloaded = False

    def _open(self, path: Path) -> Model:
        model = self._cache.get(path)
        if model is None:
            model = Model.load(path)
            self._cache[path] = model
        return model

    def preload(self) -> int:
        """Open every candidate; errors are left for the moment a model is picked."""
        own = (self.model_path, self.in_flight_path, self.several_path)
        paths = [Path(p) for p in own if p and p != SEVERAL_OFF]
        shipped = not self.model_path
        if shipped:
            paths += [p for p in sorted(self.models_dir.glob("*.onnx")) if p not in paths]
        for path in paths:
            try:
                model = self._open(path)
                m = model.meta
                self._by_kind[(m.frame, m.rotor_channel, m.role)] = path
                # the first run of a session costs more: pay it here, off the event loop
                shape = (1, model.meta.window, len(model.meta.feature_names))
                model.run_raw(np.zeros(shape, dtype=np.float32))
            except FdiError as exc:
                log.debug("preload of %s failed: %s", path, exc)
        self._preloaded = shipped and not any(
            p not in self._cache for p in paths
        )  # every candidate opened: the table is complete
        return len(self._cache)

    def _shipped(self, frame: Frame, channel: RotorChannel, role: str) -> Model:
        path = self._by_kind.get((frame.name, channel, role))  # preloaded: no file reading here
        if path is None and self._preloaded:
            raise ModelError(
                f"no model{ROLE_WORDS[role]} in {self.models_dir} for frame {frame.name!r} with "
                f"rotor channel {channel!r}"
            )
        return self._open(
            path
            if path is not None
            else find_model(self.models_dir, frame.name, channel, role=role)
        )

    def __call__(self, frame: Frame, channel: RotorChannel) -> Model:
        if self.model_path:
            return self._open(Path(self.model_path))
        return self._shipped(frame, channel, "")

    def in_flight(self, frame: Frame, channel: RotorChannel) -> Model | None:
        return self._beside(self.in_flight_path, "after", frame, channel)

    def several(self, frame: Frame, channel: RotorChannel) -> Model | None:
        if self.several_path == SEVERAL_OFF:
            return None
        return self._beside(self.several_path, "several", frame, channel)

    def _beside(self, given: str, role: str, frame: Frame, channel: RotorChannel) -> Model | None:
        """The model of ``role`` beside the vehicle's: the file ``given``, else the shipped one
        that fits; none beside a model of one's own (``--model``) or where none fits."""
        if given:
            return self._open(Path(given))
        if self.model_path:
            return None
        try:
            return self._shipped(frame, channel, role)
        except ModelError:
            return None


SEVERAL_OFF = "off"  # model.several_path: run no model for several damaged rotors


def model_picker(
    model_path: str, models_dir: str, in_flight_path: str = "", several_path: str = ""
) -> ShippedModels:
    return ShippedModels(model_path, models_dir, in_flight_path, several_path)


def noisy_models_folder(noisy_models_dir: str, model_path: str = "") -> Path | None:
    """Where the models for a flight noisier than its model's training flights are
    (``model.noisy_models_dir``): the folder given, else the project's ``models/realistic``;
    none where it is "off", or by default beside a model of one's own (``model.path``)."""
    if noisy_models_dir == NOISY_OFF or (model_path and not noisy_models_dir):
        return None
    return Path(noisy_models_dir) if noisy_models_dir else PROJECT_NOISY_MODELS


def noisy_models(noisy_models_dir: str, model_path: str = "") -> ShippedModels | None:
    """The models of ``noisy_models_folder``, picked as the shipped ones; None where none."""
    folder = noisy_models_folder(noisy_models_dir, model_path)
    return None if folder is None else ShippedModels("", str(folder))
